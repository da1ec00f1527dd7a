# expect: lerner | unknown section | did you mean 'learner'
extends: default
lerner:
  behavior: {type: multi_module_rl}
