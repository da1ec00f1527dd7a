# expect: world.light_direction | the zero vector
extends: default
world:
  light_direction: [0, 0, 0]
