# expect: lcm.prefix | channel names would be longer than LCM's 63
extends: default
lcm:
  prefix: robotrobotrobotrobotrobotrobotrobotrobotrobotrobot/
