# expect: learner.behavior_categorizer.sigma | got -0.5
extends: default
learner:
  behavior_categorizer: {type: adaptive_network, sigma: -0.5}
