# expect: learner.perception | missing perception plugin section
seed: 0
learner:
  features: {type: uv_histogram}
  behavior: {type: multi_module_rl}
  behavior_categorizer: {type: adaptive_network}
  label_categorizer: {type: adaptive_network}
  association: {type: hebbian}
  label_policy: {type: behavior_first}
