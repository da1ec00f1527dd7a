# The paper's proposed cure for the car/box colour confusion (section 3.5): UV colour
# histogram plus edge-orientation histogram as the photometric features.
#   lexlcm run uv_edge     (or: lexlcm run --set learner.features.type=uv_edge)
extends: default
learner:
  features: {type: uv_edge}
