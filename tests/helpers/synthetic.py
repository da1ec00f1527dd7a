"""A synthetic tabular world with four objects, for the behaviour learners' tests.

Test-only: the product never sees it. Test modules get it with the ``synthetic``
fixture of ``tests/conftest.py`` (this directory is not a package).

States: 0..6 principal-axis bins (theta from -90 to 90 degrees, 0 = axis across the
kick direction), 7 = "uncertain axis". Actions: 0 kick, 1 circle clockwise, 2 circle
anticlockwise. The reward is the distance the object rolled.

* ball: always in state 7; a kick rolls it far (about 3).
* box: slides a little in every pose (about 0.3).
* cylinder: rolls (up to 1.8) when its axis is across the kick (theta near 0),
  slides (0.4) when kicked along its axis; distance 0.4 + 1.4 cos^2(theta).
* car: rolls (up to 2.0) when kicked along its axis (theta near +-90), slides (0.25)
  across; distance 0.25 + 1.75 sin^2(theta) / max sin^2.

So the box's small rewards overlap the cylinder's and the car's small ones, and the
cylinder and car overlap in the oblique bins; that overlap is the difficulty.

Noise and dynamics (modelling choices, stated so that a reader can judge them):

* distance noise: Gaussian, 15 % of the mean;
* an object that rolled keeps its orientation relative to the robot, which follows
  it (same bin 60 %, one bin either way 20 % each); an object that slid turns by an
  unpredictable amount, so the robot finds it in a new random pose; the probability
  of rolling is the cos^2 / sin^2 share above (0 for the box);
* the object is lost (terminal) when it rolls beyond the camera's view, 2.8: the
  reward is then the distance seen before it left the view (2.8, 0.05 noise). The
  ball is lost on most kicks, the car and cylinder rarely;
* circling moves the robot by one bin (70 %), two (10 %) or none (20 %), rewards
  are measurement jitter (|N(0, 0.02)|);
* a trial ends after 5 kicks, on loss, or after 20 steps.

:func:`run_schedule` runs section 3.3's schedule of 60 trials through any
``behavior`` plugin, standing in for the behaviour categoriser with the module
most used for the object so far (:func:`photometric_outputs`) and for the
learner's looks with the object's index in :data:`OBJECTS`.
"""

from __future__ import annotations

import collections

import numpy as np

from lexlcm import plugins
from lexlcm.core.mmrl import BehaviorLearner, TrialResult

N_AXIS = 7
UNCERTAIN = 7
N_STATES = N_AXIS + 1
KICK, CLOCKWISE, ANTICLOCKWISE = 0, 1, 2
N_ACTIONS = 3
THETA = -90.0 + (np.arange(N_AXIS) + 0.5) * 180.0 / N_AXIS
_COS2 = np.cos(np.radians(THETA)) ** 2
_SIN2 = (1.0 - _COS2) / (1.0 - _COS2).max()
ROLL_SHARE = {"box": np.zeros(N_AXIS), "cylinder": _COS2, "car": _SIN2}
MEAN_DISTANCE = {"box": np.full(N_AXIS, 0.3), "cylinder": 0.4 + 1.4 * _COS2,
                 "car": 0.25 + 1.75 * _SIN2}
BALL_DISTANCE = 3.0
OBJECTS = ("ball", "box", "cylinder", "car")
NOISE = 0.15
VIEW_RANGE = 2.8


class SyntheticObjectWorld:
    """One object in front of the robot, as the tabular world described above."""

    def __init__(self, name: str, rng: np.random.Generator):
        self.name, self.rng = name, rng
        self.state, self.kicks, self.steps = UNCERTAIN, 0, 0

    def reset(self) -> int:
        self.kicks, self.steps = 0, 0
        self.state = UNCERTAIN if self.name == "ball" else int(self.rng.integers(N_AXIS))
        return self.state

    def step(self, action: int) -> tuple[int, float, bool, bool]:
        """Returns (next_state, reward, lost, trial_over)."""
        rng, s = self.rng, self.state
        self.steps += 1
        lost = False
        if action == KICK:
            self.kicks += 1
            mean = BALL_DISTANCE if self.name == "ball" else MEAN_DISTANCE[self.name][s]
            distance = max(0.0, mean * (1.0 + NOISE * rng.standard_normal()))
            lost = distance > VIEW_RANGE
            reward = VIEW_RANGE + 0.05 * rng.standard_normal() if lost else distance
            if self.name == "ball":
                nxt = UNCERTAIN
            elif rng.random() < ROLL_SHARE[self.name][s]:
                u = rng.random()  # rolled straight: the robot follows it
                nxt = s if u < 0.6 else (s + (1 if u < 0.8 else -1)) % N_AXIS
            else:
                nxt = int(rng.integers(N_AXIS))  # slid and turned
        else:
            reward = abs(0.02 * rng.standard_normal())
            if self.name == "ball":
                nxt = UNCERTAIN
            else:
                u = rng.random()
                shift = 1 if u < 0.7 else (2 if u < 0.8 else 0)
                nxt = (s + (shift if action == CLOCKWISE else -shift)) % N_AXIS
        self.state = nxt
        over = lost or self.kicks >= 5 or self.steps >= 20
        return nxt, float(reward), lost, over


def schedule() -> list[str]:
    """Section 3.3: 5 trials of each object in the first 20, 3 in the next 12, ..."""
    out: list[str] = []
    for block in (5, 3, 2, 2, 1, 1, 1):
        for name in OBJECTS:
            out += [name] * block
    return out  # 60 trials


def photometric_suggestion(history: list[int]) -> int | None:
    """Stand-in for the behaviour categoriser's best category: the module most used
    for this object (negative entries, no module, do not count).

    Ties go to the most recently used of the tied modules; None for an object no
    module has learnt yet.
    """
    history = [m for m in history if m >= 0]
    if not history:
        return None
    counts = collections.Counter(history)
    top = max(counts.values())
    return next(m for m in reversed(history) if counts[m] == top)


def photometric_outputs(history: list[int], n_modules: int) -> np.ndarray:
    """Stand-in for the behaviour categoriser's outputs (one per module): one-hot on
    :func:`photometric_suggestion`, all zeros when there is none."""
    outputs = np.zeros(n_modules)
    suggestion = photometric_suggestion(history)
    if suggestion is not None and suggestion < n_modules:
        outputs[suggestion] = 1.0
    return outputs


def build_learner(behavior: str, seed: int, **params) -> BehaviorLearner:
    """The ``behavior`` plugin for this world, built as the learner builds it."""
    return plugins.build("behavior", {"type": behavior, **params}, key_path="learner.behavior",
                         n_states=N_STATES, n_actions=N_ACTIONS, seed=seed, moves=(1, 2))


def run_trial(learner: BehaviorLearner, world: SyntheticObjectWorld, history: list[int]
              ) -> TrialResult:
    """One trial of ``world``'s object; ``history``: the modules of its earlier trials."""
    state = world.reset()
    learner.begin_trial(photometric_outputs(history, learner.n_modules),
                        OBJECTS.index(world.name))
    over = False
    while not over:
        action = learner.select_action(state)
        nxt, reward, lost, over = world.step(action)
        learner.observe(state, action, reward, nxt, lost)
        state = nxt
    return learner.end_trial(OBJECTS.index(world.name))


def run_schedule(seed: int, behavior: str = "multi_module_rl", **params
                 ) -> tuple[BehaviorLearner, dict[str, list[int]], list[tuple[str, TrialResult]]]:
    """Section 3.3's 60 trials through the ``behavior`` plugin (``params``: its keys).

    ``used`` is what the learner's behaviour categoriser would have been taught (it
    stands in for that): a trial's module when the result is decided, -1 (nothing)
    when not, and after a result that revised earlier trials (``revised`` or
    ``renumber``), every trial's module now, from ``trial_modules()``.

    Returns:
        ``(learner, used, results)``: ``used[name]`` the module of each trial of the
        object, in order; ``results`` ``(name, TrialResult)`` per trial.
    """
    learner = build_learner(behavior, seed, **params)
    rng = np.random.default_rng([seed, 2006])
    used: dict[str, list[int]] = collections.defaultdict(list)
    names: list[str] = []
    results = []
    for name in schedule():
        result = run_trial(learner, SyntheticObjectWorld(name, rng), used[name])
        names.append(name)
        used[name].append(result.module if result.decided else -1)
        if result.revised or result.renumber is not None:
            used.clear()
            for trial_name, module in zip(names, learner.trial_modules()):
                used[trial_name].append(module)
        results.append((name, result))
    return learner, used, results


def assert_one_module_per_object(learner: BehaviorLearner, used: dict[str, list[int]]) -> None:
    """Four modules, each object on one of its own in >= 90 % of its trials after
    the first block of five."""
    assert learner.n_modules == 4, f"{learner.n_modules} modules; trials: {dict(used)}"
    majority = {}
    for name in OBJECTS:
        after_first_block = used[name][5:]
        module, count = collections.Counter(after_first_block).most_common(1)[0]
        share = count / len(after_first_block)
        assert share >= 0.9, f"{name}: module {module} on {share:.0%} of {after_first_block}"
        majority[name] = module
    assert len(set(majority.values())) == 4, f"objects share modules: {majority}"
