# expect: world.objects | duplicate_names.yaml | objects[1].name | duplicate object name 'ball'
extends: default
world:
  objects: tests/bad_configs/objects/duplicate_names.yaml
experiment:
  training_objects: [ball]
  new_objects: [ball]
