# expect: experiment.new_objects | expected at least one object
extends: default
experiment:
  new_objects: []
  test_images_file: tests/bad_configs/objects/none.npz
