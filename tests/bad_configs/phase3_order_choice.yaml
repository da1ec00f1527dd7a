# expect: experiment.phase3_order | one of 'round_robin', 'shuffled' | got 'random'
extends: default
experiment:
  phase3_order: random
