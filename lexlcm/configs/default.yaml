# lexlcm default: the paper's experiment (Takamuku, Takahashi, Asada 2006, section 3)
# in the PyBullet world. Every key not given here takes the default of its owner;
# `lexlcm config show` prints the whole resolved config. `paper.yaml` is the published
# algorithm exactly.
seed: 0

lcm:
  url: null          # null: $LCM_DEFAULT_URL, else udpm://239.255.76.67:7667?ttl=0&recv_buf_size=2097152
  prefix: ""

learner:
  perception: {type: green_carpet}
  features: {type: uv_histogram, bins: 16}
  # The paper's modules (eqs. 2-5, Table 1: gamma 0.3) identified by posterior-predictive
  # evidence (docs/behavior_learning.md): each look's trials are scored by each module's
  # Dirichlet posterior predictive, with a Chinese restaurant prior over modules
  # (concentration alpha) times exp(look_weight x r / (1 + |r|)), r the behaviour
  # categoriser's response;
  # a look is assigned when its log posterior odds reach decision_log_odds, and every
  # look is re-assigned after every trial.
  behavior: {type: bayesian_modules, gamma: 0.3, concentration: 1.0, alpha: 1.0,
             look_weight: 2.0, decision_log_odds: 3.0,
             reward_bins: [0.05, 0.1, 0.2, 0.4, 0.8, 1.6, 3.2]}
  # Table 1: beta 1.0, alpha 0.99, w0 0.5 (both networks). sigma is not in the paper:
  # 0.15 suits the chi-square distances of eq. (14) measured between rendered views
  # (median 0.04-0.21 between views of one object, 0.38-2.0 between objects;
  # docs/categorization.md). reach (not in the paper): a unit answers 0 beyond 3 sigma.
  # cover (not in the paper, behaviour network only): a frame its module wins still makes
  # a unit when the module's nearest own unit answers it below 0.3 (about 1.55 sigma
  # away), so that a new object's few frames each trial cover its views.
  behavior_categorizer: {type: adaptive_network, beta: 1.0, alpha: 0.99, w0: 0.5, sigma: 0.15,
                         reach: 3.0, cover: 0.3}
  label_categorizer: {type: adaptive_network, beta: 1.0, alpha: 0.99, w0: 0.5, sigma: 0.15,
                      reach: 3.0}
  # Table 1: delta_inc 0.1, delta_dec 0.1
  association: {type: hebbian, delta_inc: 0.1, delta_dec: 0.1}
  # Table 1: W_limit 0.0
  label_policy: {type: behavior_first, w_limit: 0.0}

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
