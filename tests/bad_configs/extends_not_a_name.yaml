# expect: extends | expected a file name, got ['default']
extends: [default]
seed: 1
