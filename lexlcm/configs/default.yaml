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
  # its frames, not only the first (a cylinder first seen end-on, its white cap, looks
  # like nothing learnt; from the side it looks like the cylinder)
  lookalikes_all_frames: true
  # the last 8 trials of unfamiliar-looking objects that identified nothing are
  # remembered, with the modules they contradicted; a later trial of the same look
  # gives those modules up for another that identifies it (reliability >= the
  # novel_margin below) (session 9: UV + edge seed 0's new cylinder, whose first trial
  # contradicted the car's module, is no longer learnt as the car; docs/results.md)
  unidentified_memory: 8
  features: {type: uv_histogram, bins: 16}
  # Table 1: gamma 0.3, DQ_threshold 1.0. Beyond the paper (docs/behavior_learning.md),
  # each measured in the PyBullet world over seeds 0-4 (docs/results.md):
  # - spread_tolerance: a pose at the edge of a rolling window (the car kicked about 30
  #   degrees off its axis) sometimes rolls, sometimes slides; eq. (7) errors count only
  #   beyond the spread of the module's own targets there (without: duplicate car modules);
  # - try_lookalikes: an object that looks like several modules' objects is first
  #   handled with the behaviour that promises most (the car's module circles a car to
  #   where it rolls; the box's would kick it sideways, which cannot tell the two);
  # - unfamiliar_epsilon: an object that looks like nothing learnt is explored at random.
  # With the three, 4 modules on all 5 seeds (before: 4 of 5) and the Hebbian bijection
  # on 3 of 5 (before: 1 of 5).
  # - untried_lookalikes: a trial no module explains goes to a lookalike module that
  #   explains it (mean error per pair) when its Q on pairs it never tried is bounded
  #   only by its value range, not to a new module (without: a second car module when
  #   the car's module first kicks in a new pose).
  # - trial_error transition_max: every transition of a trial must be predicted (eq. 6 per
  #   step); the mean per pair let the box's module explain a car's roll in a pose where
  #   the car also slid twice in the same trial.
  # With all of them (session 3, with the world's 0.33 m circling): 4 modules, every
  # consistency >= 0.9 and the Hebbian bijection on seeds 0-9, but on seeds 10-19,
  # which that tuning never saw, all criteria on only 3 of 10 (session 5).
  # - explore_visits 3: an action counts as untried in a state until the acting module
  #   has tried it 3 times there, so that a module learns both outcomes of a pose where
  #   its object sometimes rolls and sometimes slides (the car 30-45 degrees off axis);
  # - range_spread: the value range that bounds a young module's unknown values is that
  #   of the targets it has seen, not of their means;
  # - immature_keeps: a suggested module younger than grace_trials (3) trials keeps the
  #   trial even when contradicted (section 3.3: immature modules give large errors);
  # - novel_margin 0.25: an object that looks like nothing learnt, explained by the best
  #   module only below reliability 0.25, identifies nothing (no module learns it).
  # With these four (session 5), all criteria of issue 5 on 23 of seeds 0-29 (without:
  # 17), labelling success >= 0.8 at trial 12 on 26 (without: 22); chosen on seeds 0-9.
  # - outlier_visits 6: the suggested module's one contradicting transition does not
  #   count when it has learnt that pair fewer than 6 times and the target is within
  #   its value range (a car's module that saw the car roll three times when kicked
  #   obliquely, then slide there, keeps the trial and learns the slide).
  # With it (session 6), all criteria on 38 of seeds 0-49 (without: 30), better by 1-3
  # on every ten; chosen from one failure (seed 4), seeds 10-49 held out.
  # - novel_margin 0.5 (session 7; was 0.25): in the logs of seeds 0-49, a trial of an
  #   unfamiliar box, cylinder or car identified with reliability 0-0.5 went to another
  #   object's module in 22 of 30 cases (mostly the cylinder's first oblique rolls,
  #   0.7-0.9 m, taken by the box's module), at 0.5 or more in 41 of 510. Chosen from
  #   those logs; all criteria on 40 of seeds 0-49 (with 0.25: 38) and on 9 of seeds
  #   50-59, held out (8); UV + edge >= 0.9 at trial 12 on 24 of 30 seeds (21).
  # - outlier_shortfall (session 8): the lone contradicting transition is not counted
  #   whatever the visits when the object went less far than the module predicts (a
  #   failed roll is the kick's common noise; a sliding object does not roll): UV +
  #   edge seed 9's new car kept by the car's module after one slide in state 5, where
  #   it had rolled five times. Over seeds 0-19 and 60-69 (held out) of the default and
  #   of UV + edge it changed that one decision: UV + edge >= 0.9 at trial 12 on 26 of
  #   30 (25), the default's criteria as before (25 of 30).
  # - keep_lookalikes (session 9): in a trial that starts without a suggested module,
  #   the modules the object looked like in any frame are the prior as the suggestion
  #   would be: the most reliable of them that the trial does not contradict keeps it
  #   (default seed 65: a cylinder trial of short kicks, whose later frames looked
  #   like the cylinder, went to the box's module at 0.32 against the cylinder's 0.03,
  #   and the box's module kept the cylinder's look). Over seeds 0-19 and 60-89 it
  #   changed a decision in 13 of 100 runs; the default's criteria on 3 more seeds
  #   (15, 60, 65), UV + edge >= 0.9 at trial 12 on as many (77 fixed, 67 broken).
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
