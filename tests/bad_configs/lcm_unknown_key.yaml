# expect: lcm.ttl | unknown key
extends: default
lcm:
  ttl: 1
