# The published algorithm exactly (section 2, Table 1): the behaviour network's best
# category picks the module at a trial's start, epsilon-greedy actions, the gate of
# eqs. (6)-(7), a new module when every reliability is below 0, and the label policy of
# section 2.6. Epsilon is not given in the paper. The behaviour network makes a unit only
# for a frame it classifies wrong (eqs. 8-11: cover 0).
extends: default
learner:
  behavior: {type: multi_module_rl, gamma: 0.3, dq_threshold: 1.0, epsilon: 0.2}
  behavior_categorizer: {cover: 0.0}
