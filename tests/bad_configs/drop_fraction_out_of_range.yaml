# expect: lcm.drop_fraction | expected a number in [0, 0.5], got 1.5
extends: default
lcm:
  drop_fraction: 1.5
