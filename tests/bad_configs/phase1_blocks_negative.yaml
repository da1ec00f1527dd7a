# expect: experiment.phase1_blocks[0] | got -2
extends: default
experiment:
  phase1_blocks: [-2, 3]
