# The paper's proposed cure for the car/box colour confusion (section 3.5): UV colour
# histogram plus edge-orientation histogram as the photometric features.
#   lexlcm run uv_edge     (or: lexlcm run --set learner.features.type=uv_edge)
# uv_weight 0.75 (the plugin's default is 0.5): the weight of the colour histogram's
# chi-square in the combined distance, the edge histogram's being 0.25.
extends: default
learner:
  features: {type: uv_edge, uv_weight: 0.75}
