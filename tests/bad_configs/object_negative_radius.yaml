# expect: world.objects | negative_radius.yaml | objects[0].radius
extends: default
world:
  objects: tests/bad_configs/objects/negative_radius.yaml
experiment:
  training_objects: [ball]
  new_objects: [ball]
