# expect: learner.behavior.gamma | expected a number | got 'fast'
extends: default
learner:
  behavior: {type: multi_module_rl, gamma: fast}
