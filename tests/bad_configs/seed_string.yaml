# expect: seed | expected an integer | got 'zero'
extends: default
seed: zero
