"""What an object set must have for the paper's experiment, checked through the learner's eyes.

Two checks, each returning data classes that the command line prints and the
tests inspect (``lexlcm objects check``, docs/world.md "Generated object sets"):

* **Physics** (:func:`check_physics`): each object's kick table, the reward of
  one kick per principal-axis state as the learner perceives it (section
  3.2.3), shows its class's rolling preference (section 3.1): a ball rolls
  whichever way it is kicked, a box slides whichever way, a lying cylinder rolls
  when kicked across its axis (state 3: the axis horizontal in the image) and
  slides when kicked along it (states 0 and 6: the axis vertical), a car rolls
  along its axis and slides across it. "Rolls" means a mean reward of at least
  :data:`ROLL_MIN`, "slides" at most :data:`SLIDE_MAX`; the two are
  :data:`ROLL_SLIDE_GAP` apart (the learner's ``DQ_threshold``), so every roll of
  a passing set earns at least that much more than every slide.
* **Difficulty** (:func:`check_difficulty`): colour alone names at most
  :data:`MAX_NAMED_RIGHT` of the new objects right (the paper: about 20% at the
  start of phase 3). Each new object is shown in several views; each view votes
  for the training object whose mean UV histogram is nearest by chi-square
  (eq. (14)), unless it is as far from several (colours with nothing in common
  are all 2.0 apart); the object is named by the majority.

Both see the frames through the shipped learner's perception: ``green_carpet``
segmentation and the 16 x 16 ``uv_histogram`` (:mod:`lexlcm.core.features`).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bullet_world.config import WorldConfig
from bullet_world.object_set import ObjectSet
from bullet_world.world import ACTION_KICK, World
from lexlcm.core.features import GreenCarpetPerception, Perception, UVHistogram, chi_square

__all__ = [
    "DEFAULT_TRIALS", "DEFAULT_VIEWS", "ROLL_MIN", "SLIDE_MAX", "ROLL_SLIDE_GAP",
    "MAX_NAMED_RIGHT", "PREFERENCES", "CHECK_POSES_DEG", "POSE_JITTER_DEG",
    "default_perception", "kick_rewards_by_state", "check_poses_deg", "judge_kick_table",
    "PhysicsCheck", "check_physics", "ColourNaming", "DifficultyCheck", "check_difficulty",
    "format_physics", "format_difficulty",
]

#: Kicks per object in the physics check (one per pose of :data:`CHECK_POSES_DEG`).
DEFAULT_TRIALS = 4
#: Views per object in the difficulty check.
DEFAULT_VIEWS = 6

#: Mean reward (metres at ``reward_scale`` 1) of a state in which an object rolls: at least.
ROLL_MIN = 1.3
#: Mean reward of a state in which an object slides: at most.
SLIDE_MAX = 0.3
#: ``ROLL_MIN - SLIDE_MAX``: the learner's ``DQ_threshold`` (Table 1), so a module
#: that learnt a slide sees an action value error above it on every roll.
ROLL_SLIDE_GAP = ROLL_MIN - SLIDE_MAX
#: New objects that colour alone may name right.
MAX_NAMED_RIGHT = 1

#: Rolling preference of each shape, in words.
PREFERENCES = {"sphere": "both ways", "box": "neither way", "cylinder": "across its axis",
               "car": "along its axis"}

#: Trial ``i`` of the physics check puts the object's long axis at
#: ``CHECK_POSES_DEG[i % 4]`` to the kick (0 along, 90 across, 180 along from
#: the other end, 270 across from the other side), plus a jitter.
CHECK_POSES_DEG = (0.0, 90.0, 180.0, 270.0)
#: The jitter: uniform in +- this, degrees, drawn from the world seed and the trial.
POSE_JITTER_DEG = 8.0

_STREAM_JITTER = 4  # the world's streams are 0-3
_TIE = 1e-9  # chi-square distances closer than this are equal


def default_perception() -> Perception:
    """The shipped learner's perception: ``green_carpet`` with a 16 x 16 UV histogram."""
    return GreenCarpetPerception(features=UVHistogram(bins=16))


def check_poses_deg(n_trials: int, seed: int = 0) -> list[float]:
    """Relative yaws of the physics check's trials ``0 .. n_trials - 1``, degrees."""
    out = []
    for i in range(n_trials):
        jitter = np.random.default_rng([seed, _STREAM_JITTER, i]).uniform(-1.0, 1.0)
        out.append(CHECK_POSES_DEG[i % len(CHECK_POSES_DEG)] + POSE_JITTER_DEG * float(jitter))
    return out


def kick_rewards_by_state(world: World, name: str, n_trials: int, *,
                          perception: Perception | None = None,
                          relative_yaws_deg: Sequence[float] | None = None
                          ) -> dict[int, list[float]]:
    """Rewards of one kick in trials ``0 .. n_trials - 1`` of ``name``, keyed by perceived state.

    The first frame of each trial goes through ``perception`` for the state;
    then the robot kicks once and the reward is recorded under that state.

    Args:
        world: the world (its seed decides the trials' start poses and aim).
        name: an object of the world's set.
        n_trials: number of trials.
        perception: default :func:`default_perception`.
        relative_yaws_deg: the object's long axis relative to the kick in each
            trial (see :meth:`World.start_trial`); ``None`` = the trial's drawn pose.
    """
    perception = perception or default_perception()
    if relative_yaws_deg is not None and len(relative_yaws_deg) < n_trials:
        raise ValueError(f"need {n_trials} relative yaws, got {len(relative_yaws_deg)}")
    rewards: dict[int, list[float]] = defaultdict(list)
    for i in range(n_trials):
        yaw = None if relative_yaws_deg is None else relative_yaws_deg[i]
        observation = world.start_trial(name, i, relative_yaw_deg=yaw)
        state = perception.perceive(observation.rgb).state
        rewards[state].append(world.step(ACTION_KICK).reward)
    return dict(rewards)


# --------------------------------------------------------------------------- physics

@dataclass(frozen=True)
class PhysicsCheck:
    """One object's kick table and whether it shows its class's rolling preference.

    Attributes:
        name, label, shape: the object.
        rewards: perceived state -> the rewards of the kicks seen in it.
        rolling_states: the states in which the class rolls (judged: mean >= ROLL_MIN).
        sliding_states: the states in which it slides (judged: mean <= SLIDE_MAX).
        failures: one line per broken rule; empty when it passes.
    """

    name: str
    label: str
    shape: str
    rewards: Mapping[int, tuple[float, ...]]
    rolling_states: tuple[int, ...]
    sliding_states: tuple[int, ...]
    failures: tuple[str, ...]

    @property
    def passed(self) -> bool:
        return not self.failures

    @property
    def preference(self) -> str:
        return PREFERENCES[self.shape]


def judge_kick_table(shape: str, rewards: Mapping[int, Sequence[float]],
                     perception: Perception | None = None
                     ) -> tuple[tuple[int, ...], tuple[int, ...], tuple[str, ...]]:
    """The states in which a class must roll and slide, and the rules ``rewards`` breaks.

    A ball must roll in every state it is seen in, a box slide in every one; a
    cylinder must roll in the state of an image-horizontal axis (across the
    kick) and slide in the two of a vertical one (along it), pooled; a car the
    other way round. A state that must roll or slide and was never perceived is
    a failure too: the learner would not see the preference.

    Args:
        shape: ``sphere``, ``box``, ``cylinder`` or ``car``.
        rewards: perceived state -> rewards of the kicks seen in it.
        perception: numbers the states (default :func:`default_perception`).

    Returns:
        ``(rolling_states, sliding_states, failures)``.
    """
    perception = perception or default_perception()
    along = (0, perception.n_axis_states - 1)
    across = (perception.state_of(0.0, float("inf")),)
    seen = tuple(sorted(rewards))
    # groups of states judged together: each seen state of a ball or box alone
    rolling, sliding = {
        "sphere": ([(s,) for s in seen], []),
        "box": ([], [(s,) for s in seen]),
        "cylinder": ([across], [along]),
        "car": ([along], [across]),
    }[shape]
    failures = [] if rewards else ["no kick"]
    for groups, rolls in ((rolling, True), (sliding, False)):
        for states in groups:
            values = [r for s in states for r in rewards.get(s, ())]
            where = ("states " if len(states) > 1 else "state ") + "/".join(map(str, states))
            if not values:
                failures.append(f"{where} never perceived: no kick that should "
                                f"{'roll' if rolls else 'slide'} it was seen there")
                continue
            mean = float(np.mean(values))
            if rolls and mean < ROLL_MIN:
                failures.append(f"{where}: mean {mean:.2f} < {ROLL_MIN:g}: does not roll")
            elif not rolls and mean > SLIDE_MAX:
                failures.append(f"{where}: mean {mean:.2f} > {SLIDE_MAX:g}: does not only "
                                f"slide")
    return _flat(rolling), _flat(sliding), tuple(failures)


def _flat(groups: Sequence[Sequence[int]]) -> tuple[int, ...]:
    return tuple(sorted({s for group in groups for s in group}))


def check_physics(objects: ObjectSet, *, trials: int = DEFAULT_TRIALS, seed: int = 0,
                  config: WorldConfig | Mapping[str, Any] | None = None,
                  perception: Perception | None = None,
                  names: Sequence[str] | None = None) -> list[PhysicsCheck]:
    """Kick each object ``trials`` times in the poses of :func:`check_poses_deg` and judge it.

    Args:
        objects: the object set.
        trials: kicks per object (at least 2: along and across).
        seed: world seed (start positions, aim error, pose jitter).
        config: world config (default: the shipped defaults).
        perception: default :func:`default_perception`.
        names: objects to check (default: all, in file order).
    """
    if trials < 2:
        raise ValueError(f"trials must be at least 2 (a kick along and one across), got {trials}")
    perception = perception or default_perception()
    yaws = check_poses_deg(trials, seed)
    out = []
    with World(config, objects, seed) as world:
        for spec in (objects[n] for n in (names or objects.names)):
            rewards = kick_rewards_by_state(world, spec.name, trials, perception=perception,
                                            relative_yaws_deg=yaws)
            rolling, sliding, failures = judge_kick_table(spec.shape, rewards, perception)
            out.append(PhysicsCheck(name=spec.name, label=spec.label, shape=spec.shape,
                                    rewards={s: tuple(rewards[s]) for s in sorted(rewards)},
                                    rolling_states=rolling, sliding_states=sliding,
                                    failures=failures))
    return out


# --------------------------------------------------------------------------- difficulty

@dataclass(frozen=True)
class ColourNaming:
    """What colour alone says a new object is.

    Attributes:
        name, label: the new object.
        votes: training object name -> views of the new object nearest to it.
        nearest: the training object with most votes (None when no view was nearer
            to one training object than to all others).
        named: that object's label.
        distances: training object name -> chi-square between the new object's
            mean histogram and the training object's.
    """

    name: str
    label: str
    votes: Mapping[str, int]
    nearest: str | None
    named: str | None
    distances: Mapping[str, float]

    @property
    def right(self) -> bool:
        return self.named == self.label


@dataclass(frozen=True)
class DifficultyCheck:
    """Colour alone on the new objects.

    Attributes:
        namings: one per new object, in file order.
        views: views rendered per object.
        problems: what kept the check from judging the set (an object never
            segmented, no training or no new objects); empty normally.
    """

    namings: tuple[ColourNaming, ...]
    views: int
    problems: tuple[str, ...] = ()

    @property
    def right(self) -> int:
        """New objects colour alone names right."""
        return sum(n.right for n in self.namings)

    @property
    def failures(self) -> tuple[str, ...]:
        """One line per broken rule; empty when it passes."""
        too_many = () if self.right <= MAX_NAMED_RIGHT else (
            f"colour alone names {self.right} of {len(self.namings)} new objects right "
            f"(at most {MAX_NAMED_RIGHT})",)
        return self.problems + too_many

    @property
    def passed(self) -> bool:
        return not self.failures


def _histograms(world: World, name: str, views: int, perception: Perception) -> np.ndarray:
    found = []
    for i in range(views):
        percept = perception.perceive(world.present(name, i).rgb)
        if percept.found:
            found.append(percept.features)
    return np.array(found)


def check_difficulty(objects: ObjectSet, *, views: int = DEFAULT_VIEWS, seed: int = 0,
                     config: WorldConfig | Mapping[str, Any] | None = None,
                     perception: Perception | None = None) -> DifficultyCheck:
    """Name each new object by colour alone and count the right names.

    Every object is shown ``views`` times (:meth:`World.present`, poses from
    ``seed``); a training object's colour is the mean UV histogram of its views.

    Args:
        objects: the object set (needs training and new objects).
        views: views per object.
        seed: world seed (the presentations' poses).
        config: world config (default: the shipped defaults).
        perception: default :func:`default_perception`; it needs a feature extractor.
    """
    if views < 1:
        raise ValueError(f"views must be at least 1, got {views}")
    perception = perception or default_perception()
    training, new = objects.with_role("training"), objects.with_role("new")
    problems = []
    if not training or not new:
        problems.append("the set needs training and new objects")
    with World(config, objects, seed) as world:
        seen = {spec.name: _histograms(world, spec.name, views, perception)
                for spec in (*training, *new)}
    for name, h in seen.items():
        if len(h) == 0:
            problems.append(f"{name}: not segmented in any of {views} views")
    centres = {s.name: seen[s.name].mean(axis=0) for s in training if len(seen[s.name])}
    namings = []
    for spec in new:
        h = seen[spec.name]
        votes = {t: 0 for t in centres}
        distances: dict[str, float] = {}
        if len(h) and centres:
            for view in h:
                d = {t: chi_square(view, c) for t, c in centres.items()}
                best = min(d.values())
                closest = [t for t in d if d[t] - best <= _TIE]
                # a view as far from several training objects (disjoint colours: 2.0
                # from each) names none of them
                if len(closest) == 1:
                    votes[closest[0]] += 1
            mean = h.mean(axis=0)
            distances = {t: float(chi_square(mean, c)) for t, c in centres.items()}
        nearest = None
        if any(votes.values()):
            # ties go to the nearer mean histogram
            nearest = max(centres, key=lambda t: (votes[t], -distances[t]))
        namings.append(ColourNaming(name=spec.name, label=spec.label, votes=votes,
                                    nearest=nearest,
                                    named=None if nearest is None else objects[nearest].label,
                                    distances=distances))
    return DifficultyCheck(namings=tuple(namings), views=views, problems=tuple(problems))


# --------------------------------------------------------------------------- printing

def format_physics(results: Sequence[PhysicsCheck], n_states: int = 8) -> str:
    """A table: per object, the mean reward per perceived state (kicks in brackets), the verdict.

    Columns are states ``0 .. n_states - 1``, and ``none`` when a first frame
    showed no object (state -1).
    """
    states = sorted(set(range(n_states)).union(*(r.rewards for r in results)))
    head = f"{'object':<14}{'shape':<10}" + "".join(
        f"{'none' if s < 0 else s:>10}" for s in states)
    lines = [f"{'':<24}mean reward per perceived state (kicks)",
             head + "  verdict", "-" * (len(head) + 32)]
    for r in results:
        cells = []
        for s in states:
            values = r.rewards.get(s, ())
            cells.append(f"{np.mean(values):6.2f} ({len(values)})" if values else f"{'.':>10}")
        verdict = "pass" if r.passed else "FAIL"
        lines.append(f"{r.name:<14}{r.shape:<10}{''.join(cells)}  {verdict}: rolls "
                     f"{r.preference}")
        lines.extend(f"{'':<24}{failure}" for failure in r.failures)
    return "\n".join(lines)


def format_difficulty(result: DifficultyCheck) -> str:
    """A table: per new object, what colour alone names it, its votes and chi-square distances."""
    lines = [f"{'new object':<14}{'label':<10}{'nearest':<12}{'named':<10}{'right':<7}"
             f"votes / {result.views} views; chi-square to each training object",
             "-" * 100]
    for n in result.namings:
        votes = ", ".join(f"{t} {v}" for t, v in n.votes.items())
        dist = ", ".join(f"{t} {d:.2f}" for t, d in n.distances.items())
        lines.append(f"{n.name:<14}{n.label:<10}{n.nearest or '(none)':<12}"
                     f"{n.named or '(none)':<10}"
                     f"{'yes' if n.right else 'no':<7}{votes}; {dist}")
    verdict = "pass" if result.passed else "FAIL"
    lines.append(f"colour alone names {result.right} of {len(result.namings)} new objects "
                 f"right (at most {MAX_NAMED_RIGHT}): {verdict}")
    lines.extend(f"  {problem}" for problem in result.problems)
    return "\n".join(lines)
