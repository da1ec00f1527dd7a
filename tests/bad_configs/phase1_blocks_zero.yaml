# expect: experiment.phase1_blocks[0] | expected a block length >= 1, got 0
extends: default
experiment:
  phase1_blocks: [0]
