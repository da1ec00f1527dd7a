# expect: learner.behavior.type | missing key 'type'
seed: 0
learner:
  perception: {type: green_carpet}
  features: {type: uv_histogram}
  behavior: {gamma: 0.3}
  behavior_categorizer: {type: adaptive_network}
  label_categorizer: {type: adaptive_network}
  association: {type: hebbian}
  label_policy: {type: behavior_first}
