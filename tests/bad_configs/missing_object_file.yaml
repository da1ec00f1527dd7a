# expect: world.objects | tests/bad_configs/objects/does_not_exist.yaml | cannot read object file
extends: default
world:
  objects: tests/bad_configs/objects/does_not_exist.yaml
