# expect: experiment.training_objects[1] | unknown object 'teddy'
extends: default
experiment:
  training_objects: [ball, teddy]
