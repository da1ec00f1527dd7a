# expect: learner.behavior.gama | unknown key | did you mean 'gamma'
extends: default
learner:
  behavior: {type: multi_module_rl, gama: 0.3}
