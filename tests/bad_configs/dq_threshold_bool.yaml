# expect: learner.behavior.dq_threshold | expected a number | got True
extends: default
learner:
  behavior: {type: multi_module_rl, dq_threshold: true}
