# lexlcm default: the paper's experiment (Takamuku, Takahashi, Asada 2006, section 3)
# in the PyBullet world. Every key not given here takes the default of its owner;
# `lexlcm config show` prints the whole resolved config.
seed: 0

lcm:
  url: null          # null: $LCM_DEFAULT_URL, else udpm://239.255.76.67:7667?ttl=0&recv_buf_size=2097152
  prefix: ""

learner:
  perception: {type: green_carpet}
  # the photometric module choice at a trial's start is trusted when a unit of that
  # behaviour category responds at least this much (eq. 8; 0.1 = chi-square 0.32 at sigma 0.15)
  familiar_response: 0.1
  # a trial that decisively contradicts its photometric module choice is learnt by the
  # behaviour categoriser until it agrees (up to 10 more presentations a frame)
  relearn_repeats: 10
  # a trial that no module explains may go to a module the object looked like in any of
  # its frames, not only the first (a cylinder seen end-on, its white cap, looks like
  # nothing learnt; from the side it looks like the cylinder)
  lookalikes_all_frames: true
  # the last 8 trials of unfamiliar-looking objects that identified nothing are
  # remembered with the modules they contradicted; a later trial of the same look
  # gives those modules up for another that identifies it (reliability >= novel_margin)
  unidentified_memory: 8
  features: {type: uv_histogram, bins: 16}
  # Table 1: gamma 0.3, DQ_threshold 1.0. The other keys extend the paper's gate (eqs.
  # 6-7) for a world where one pose of one object sometimes rolls and sometimes slides
  # (docs/behavior_learning.md has each one's rule):
  # - spread_tolerance: eq. (7) errors count only beyond the spread of the module's own
  #   targets for that state-action pair;
  # - try_lookalikes: an object that looks like several modules' objects is first handled
  #   with the behaviour that promises most;
  # - unfamiliar_epsilon: an object that looks like nothing learnt is explored at random;
  # - untried_lookalikes: a trial no module explains goes to a lookalike module whose Q on
  #   the pairs it never tried is bounded only by its value range, not to a new module;
  # - trial_error transition_max: every transition of a trial must be predicted (eq. 6
  #   per step), not their mean;
  # - explore_visits 3: an action counts as untried in a state until the acting module
  #   has tried it 3 times there;
  # - range_spread: a young module's unknown values are bounded by the range of the
  #   targets it has seen, not of their means;
  # - immature_keeps: a suggested module younger than grace_trials (3) trials keeps the
  #   trial even when contradicted (section 3.3: immature modules give large errors);
  # - novel_margin 0.5: an object that looks like nothing learnt identifies a module only
  #   with reliability at least 0.5; below, the trial identifies nothing;
  # - outlier_visits 6: the suggested module's one contradicting transition does not
  #   count when it has learnt that pair fewer than 6 times and the target is within its
  #   value range;
  # - outlier_shortfall: that lone contradiction is not counted, whatever the visits,
  #   when the object went less far than the module predicts (a failed roll is the
  #   kick's common noise; a sliding object does not roll);
  # - keep_lookalikes: in a trial that starts without a suggested module, the modules the
  #   object looked like in any frame are the prior, as the suggestion would be.
  behavior: {type: multi_module_rl, gamma: 0.3, dq_threshold: 1.0, spread_tolerance: true,
             try_lookalikes: true, unfamiliar_epsilon: 1.0, untried_lookalikes: true,
             trial_error: transition_max, explore_visits: 3, range_spread: true,
             immature_keeps: true, novel_margin: 0.5, outlier_visits: 6,
             outlier_shortfall: true, keep_lookalikes: true}
  # Table 1: beta 1.0, alpha 0.99, w0 0.5 (both networks). sigma is not in the paper:
  # 0.15 suits the chi-square distances of eq. (14) measured between rendered views
  # (median 0.04-0.21 between views of one object, 0.38-2.0 between objects;
  # docs/categorization.md).
  behavior_categorizer: {type: adaptive_network, beta: 1.0, alpha: 0.99, w0: 0.5, sigma: 0.15}
  label_categorizer: {type: adaptive_network, beta: 1.0, alpha: 0.99, w0: 0.5, sigma: 0.15}
  # Table 1: delta_inc 0.1, delta_dec 0.1
  association: {type: hebbian, delta_inc: 0.1, delta_dec: 0.1}
  # Table 1: W_limit 0.0
  label_policy: {type: behavior_first, w_limit: 0.0}

world:
  # Each frame is drawn as two halves at once, the bottom one in a worker process: the
  # same pixels (tests/world/test_split_render.py) in about half the time on two cores.
  split_render: true

experiment:
  training_objects: [ball, box, cylinder, car]
  new_objects: [new_ball, new_box, new_cylinder, new_car]
  phase1_trials: 60
  phase1_blocks: [5, 3, 2, 1]
  phase2_repetitions: 5
  phase3_trials: 20
  test_images_per_object: 100

caregiver:
  mode: auto

run:
  world: bullet
  restart_dead: false
  record_log: false
