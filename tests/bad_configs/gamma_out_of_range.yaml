# expect: learner.behavior.gamma | expected a number in (0, 1), got 1.5
extends: default
learner:
  behavior: {type: multi_module_rl, gamma: 1.5}
