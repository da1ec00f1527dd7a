# expect: learner.label_categorizer.alpha | got 2
extends: default
learner:
  label_categorizer: {type: adaptive_network, alpha: 2}
