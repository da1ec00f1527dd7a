# expect: experiment.phase1_blocks | expected at least one block length
extends: default
experiment:
  phase1_blocks: []
