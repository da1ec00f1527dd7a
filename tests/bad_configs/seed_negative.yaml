# expect: seed | expected an integer in [0, inf), got -1
extends: default
seed: -1
