# expect: world.light_direction | expected 3 finite numbers | nan
extends: default
world:
  light_direction: [.nan, 0.3, 1.0]
