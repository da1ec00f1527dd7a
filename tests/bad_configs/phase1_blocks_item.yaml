# expect: experiment.phase1_blocks | item 1 is 'x'
extends: default
experiment:
  phase1_blocks: [5, x]
