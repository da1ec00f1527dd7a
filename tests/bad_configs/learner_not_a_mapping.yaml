# expect: learner | expected a mapping, got 5
extends: default
learner: 5
