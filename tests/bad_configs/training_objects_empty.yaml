# expect: experiment.training_objects | expected at least one object
extends: default
experiment:
  training_objects: []
