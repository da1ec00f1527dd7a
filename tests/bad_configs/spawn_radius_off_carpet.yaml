# expect: world.spawn_radius_m | objects would start off the carpet
extends: default
world:
  spawn_radius_m: 2.0
  carpet_size_m: 3.0
