# expect: world.camera_near_m | must be nearer than the far plane
extends: default
world:
  camera_near_m: 0.9
  camera_far_m: 0.6
