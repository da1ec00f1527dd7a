# expect: lcm.request_timeout_s | got 0
extends: default
lcm:
  request_timeout_s: 0
