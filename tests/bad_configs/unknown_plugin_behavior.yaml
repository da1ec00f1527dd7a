# expect: learner.behavior.type | unknown behavior plugin type 'q_learning' | registered:
extends: default
learner:
  behavior: {type: q_learning}
