# expect: YAML syntax error | yaml_unclosed_mapping.yaml:5
extends: default
learner:
  behavior: {type: multi_module_rl, gamma: 0.3
  label_policy: {type: behavior_first}
