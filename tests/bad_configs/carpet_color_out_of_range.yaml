# expect: world.carpet_color | expected 3 numbers in [0, 1] | [5.0, 5.0, 5.0]
extends: default
world:
  carpet_color: [5, 5, 5]
