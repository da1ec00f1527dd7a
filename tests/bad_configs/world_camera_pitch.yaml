# expect: world.camera_pitch_deg | expected a number in [10, 89], got 5
extends: default
world:
  camera_pitch_deg: 5
