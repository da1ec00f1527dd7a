# expect: learner.features.type | unknown features plugin type 'uv_histgram' | did you mean 'uv_histogram'
extends: default
learner:
  features: {type: uv_histgram, bins: 16}
