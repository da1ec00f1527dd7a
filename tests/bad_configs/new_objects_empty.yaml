# expect: experiment.new_objects | expected at least one object
extends: default
experiment:
  new_objects: []
