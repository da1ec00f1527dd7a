# The paper's proposed cure for the car/box colour confusion (section 3.5): UV colour
# histogram plus edge-orientation histogram as the photometric features.
#   lexlcm run uv_edge     (or: lexlcm run --set learner.features.type=uv_edge)
# uv_weight 0.75 (the plugin's default is 0.5): over seeds 0-9 labelling success at
# trial 12 reached 0.9 on 7 seeds (mean 0.89) against 5 (mean 0.85) with 0.5, with
# session 4's default behaviour learning; with those of sessions 5 and 6, 7 of 10
# (mean 0.91); with session 7's, 8 of 10 (mean 0.94); with session 9's, 10 of 10
# (mean 0.99) (docs/results.md).
extends: default
learner:
  features: {type: uv_edge, uv_weight: 0.75}
