# Baseline: the paper's "existing methods" (section 3.5): labels by the label
# network alone, ignoring behaviour. Same experiment as the default otherwise.
#   lexlcm run visual_only     (or: lexlcm run --set learner.label_policy.type=visual_only)
extends: default
learner:
  label_policy: {type: visual_only}
