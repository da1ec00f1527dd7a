# expect: experiment.phase1_trials | got -4
extends: default
experiment:
  phase1_trials: -4
