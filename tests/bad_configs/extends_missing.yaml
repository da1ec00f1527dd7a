# expect: nowhere.yaml | no such file
extends: nowhere.yaml
seed: 1
