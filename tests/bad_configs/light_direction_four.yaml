# expect: world.light_direction | expected 3 finite numbers
extends: default
world:
  light_direction: [0.4, 0.3, 1.0, 1.0]
