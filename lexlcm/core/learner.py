"""The learner: the paper's four sub-processes (section 2.1) composed from plugins.

A. learn object-oriented behaviours        -> ``behavior`` (multi-module RL, eqs. 1-7)
B. categorise the photometric feature space by behaviour -> ``behavior_categorizer`` (eqs. 8-11)
C. categorise it by the caregiver's labels                -> ``label_categorizer`` (eqs. 8-11)
D. learn the behaviour-label correspondence               -> ``association`` (eqs. 12-13)
and the label association policy of section 2.6             -> ``label_policy``.

The learner sees only pixels: every input is an RGB frame, which ``perception``
turns into the state variable (principal-axis state, section 3.2.3) and the
photometric features (UV histogram, section 3.2.2). Rewards and "object lost"
come from the world's step result, as they would from the real robot.

Order of calls for one trial (a node or a test drives it)::

    percept = learner.begin_trial(rgb)            # module chosen photometrically (B)
    while not done:
        action = learner.choose_action()          # epsilon-greedy in the gated module
        ... the world acts ...
        learner.observe_step(action, reward, rgb_after, object_lost)
    summary = learner.end_trial()                 # assign, re-plan (eq. 4), train B

and, at any time between trials::

    learner.teach_label(word, rgb)                # C, and D when learn_on = "label"
    answer = learner.answer(rgb)                  # section 2.6
    status = learner.status()

When the behaviour categoriser (B) learns: at the end of each trial every frame
in which the object was found is trained with the module that the trial was
assigned to (the identification of A labels the photometric features). A
behaviour learner that revises earlier assignments (``bayesian_modules``) gets the
categoriser rebuilt from every stored frame under its trial's module now.

Looks: the learner tells the behaviour learner which trials look alike. Two trials
have one look when a frame of one lies within ``same_look`` (chi-square, eq. 14) of a
frame of the other, directly or through other trials (views of one object lie closer
than that, different objects farther: docs/behavior_learning.md). A trial near no
stored trial has a look of its own; a trial near several looks joins them.
When the Hebbian network (D) learns: with ``learn_on: label`` (default) when
the caregiver gives a word, between the label just taught and the behaviour
that the behaviour categoriser selects for the same frame; with ``learn_on:
capture`` (the paper's literal wording) on every frame the learner captures,
between the best-matching behaviour and the best-matching label.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lexlcm import plugins
from lexlcm.core.distance import chi_square_to_many
from lexlcm.core.features import Percept
from lexlcm.errors import CheckpointError

N_ACTIONS = 3  # kick forward, circle clockwise, circle anticlockwise (Fig. 10b)
ACTION_NAMES = ("kick", "circle_cw", "circle_ccw")
MOVES = (1, 2)  # the actions that take the robot round the object, spending no kick

CHECKPOINT_FORMAT = 1
#: The file names of the last checkpoint and of the one before it (see :func:`save_tree`).
CURRENT = "state.json"
PREVIOUS = "previous.json"


@dataclass
class TrialSummary:
    """What one trial did, for the event log and Fig. 11."""

    trial: int
    module: int
    created: bool
    suggested_module: int | None
    n_modules: int
    reliability: list[float]
    action_value_error: list[float]
    steps: int
    kicks: int
    rewards: list[float]
    actions: list[int]
    states: list[int]
    frames_trained: int
    #: the learner's id of what the object looked like (trials of one look are one object)
    look: int = -1
    #: the module is decided (False: the behaviour learner's tentative guess)
    decided: bool = True


@dataclass
class Answer:
    """The learner's answer to "what is this?" (section 2.6)."""

    word: str | None
    path: str                      # "behavior" | "label" | "none"
    behavior: int | None
    behavior_output: float
    label: int | None
    label_output: float
    hebbian_weight: float
    behavior_outputs: list[float] = field(default_factory=list)
    label_outputs: list[float] = field(default_factory=list)
    found: bool = True


class Learner:
    """The whole learning side of lexlcm, seeded and checkpointable.

    Args:
        config: the validated ``learner`` section (see :mod:`lexlcm.config.schema`).
        seed: seed of the learner's random streams.
    """

    def __init__(self, config: dict[str, Any], seed: int):
        self.config = config
        self.seed = int(seed)
        seeds = np.random.SeedSequence([self.seed, 0x1E8]).spawn(2)
        self.features = plugins.build("features", config["features"], key_path="learner.features")
        self.perception = plugins.build("perception", config["perception"],
                                        key_path="learner.perception", features=self.features)
        self.behavior = plugins.build("behavior", config["behavior"], key_path="learner.behavior",
                                      n_states=self.perception.n_states, n_actions=N_ACTIONS,
                                      seed=np.random.default_rng(seeds[0]), moves=MOVES)
        dim = self.features.dim
        self.behavior_net = plugins.build("categorizer", config["behavior_categorizer"],
                                          key_path="learner.behavior_categorizer", dim=dim)
        self.label_net = plugins.build("categorizer", config["label_categorizer"],
                                       key_path="learner.label_categorizer", dim=dim)
        self.hebbian = plugins.build("association", config["association"],
                                     key_path="learner.association")
        self.policy = plugins.build("label_policy", config["label_policy"],
                                    key_path="learner.label_policy")
        self.max_steps_per_trial = int(config.get("max_steps_per_trial", 20))
        self.same_look = float(config.get("same_look", 0.05))
        #: every trial with transitions: its frames (F, D) and its look
        self._trial_store: list[tuple[np.ndarray, int]] = []
        self.words: list[str] = []
        self.trials_done = 0
        self.labels_given = 0
        #: JSON-able bookkeeping of the shell that drives the learner (e.g. the last
        #: trial id and label seq it processed), saved with every checkpoint.
        self.meta: dict[str, Any] = {}
        # in-trial state
        self.in_trial = False
        self._state: int = -1
        self._trial_features: list[np.ndarray] = []
        self._trial_rewards: list[float] = []
        self._trial_actions: list[int] = []
        self._trial_states: list[int] = []
        self._look: int | None = None
        self.last_summary: TrialSummary | None = None

    # ----------------------------------------------------------------- trials
    def begin_trial(self, rgb: np.ndarray):
        """Start a trial on the first frame; choose the module photometrically (B)."""
        if self.in_trial:
            raise RuntimeError("begin_trial() while a trial is running: call end_trial() first")
        percept = self.perception.perceive(rgb)
        self.in_trial = True
        self._trial_features = []
        self._trial_rewards, self._trial_actions, self._trial_states = [], [], []
        photometric = np.zeros(0)
        self._look = None
        if percept.found:
            self._capture(percept.features)
            # Section 2.3.1: before any transition the module is chosen photometrically
            photometric = self.behavior_net.outputs(percept.features)
            self._look = self._look_of([percept.features])
        self._state = percept.state
        self.behavior.begin_trial(photometric, self._look)
        return percept

    @property
    def steps_in_trial(self) -> int:
        """Steps observed in the current trial."""
        return len(self._trial_actions)

    def choose_action(self) -> int:
        """The next action in the current state (epsilon-greedy in the gated module)."""
        state = self._state if self._state >= 0 else self.perception.n_states - 1
        return int(self.behavior.select_action(state))

    def observe_step(self, action: int, reward: float, rgb: np.ndarray | None,
                     object_lost: bool):
        """Take the world's step result and the frame seen after the action."""
        if not self.in_trial:
            raise RuntimeError("observe_step() outside a trial")
        percept = self.perception.perceive(rgb) if rgb is not None else None
        terminal = bool(object_lost) or percept is None or not percept.found
        next_state = -1 if terminal else percept.state
        state = self._state if self._state >= 0 else self.perception.n_states - 1
        info = self.behavior.observe(state, int(action), float(reward), next_state, terminal)
        self._trial_states.append(state)
        self._trial_actions.append(int(action))
        self._trial_rewards.append(float(reward))
        if percept is not None and percept.found:
            self._capture(percept.features)
        self._state = next_state
        return info

    def end_trial(self) -> TrialSummary:
        """Assign the trial to a module (A), re-plan, and train the behaviour net (B)."""
        if not self.in_trial:
            raise RuntimeError("end_trial() outside a trial")
        near = self._looks_near(self._trial_features) if self._trial_features else []
        look = near[0] if near else 1 + max((g for _, g in self._trial_store), default=-1)
        suggested = getattr(self.behavior, "suggested_module", None)
        result = self.behavior.end_trial(look, near[1:])
        module = int(result.module)
        if result.n_transitions:
            frames = (np.stack(self._trial_features) if self._trial_features
                      else np.zeros((0, self.features.dim)))
            self._trial_store = [(f, look if g in near else g) for f, g in self._trial_store]
            self._trial_store.append((frames, look))
        if result.renumber is not None:
            self._renumber_behaviors(result.renumber)
        if result.revised:
            self._rebuild_behavior_net()
        elif module >= 0:
            # B (section 2.4): the trial's frames are categorised by its likeliest behaviour
            for x in self._trial_features:
                self.behavior_net.train(x, module)
        self.hebbian.resize(self.behavior.n_modules, len(self.words))
        summary = TrialSummary(
            trial=self.trials_done, module=module, created=bool(result.created),
            suggested_module=suggested, look=look,
            decided=bool(result.decided),
            n_modules=int(self.behavior.n_modules),
            reliability=[float(v) for v in np.asarray(result.reliability).ravel()],
            action_value_error=[float(v) for v in np.asarray(result.action_value_error).ravel()],
            steps=len(self._trial_actions), kicks=self._trial_actions.count(0),
            rewards=list(self._trial_rewards), actions=list(self._trial_actions),
            states=list(self._trial_states), frames_trained=len(self._trial_features))
        self.trials_done += 1
        self.in_trial = False
        self._trial_features = []
        self._state = -1
        self.last_summary = summary
        return summary

    def _look_of(self, frames: list[np.ndarray]) -> int | None:
        """The look of the stored trial with a frame nearest to one of ``frames``, if
        that is within ``same_look`` (chi-square, eq. 14)."""
        best, best_d = None, self.same_look
        for stored, look in self._trial_store:
            d = _nearest(frames, stored)
            if d <= best_d:
                best, best_d = look, d
        return best

    def _looks_near(self, frames: list[np.ndarray]) -> list[int]:
        """The looks, oldest first, of the stored trials with a frame within
        ``same_look`` of one of ``frames`` (chi-square, eq. 14): one object, so a trial
        near several looks joins them into the oldest."""
        near: set[int] = set()
        for stored, look in self._trial_store:
            if look not in near and _nearest(frames, stored) <= self.same_look:
                near.add(look)
        return sorted(near)

    def _renumber_behaviors(self, renumber: list[int]) -> None:
        """Carry the Hebbian weights of the behaviours the behaviour learner kept over
        to their new indices; a behaviour it removed loses its weights."""
        old = np.asarray(self.hebbian.weights, dtype=np.float64)
        weights = np.zeros((self.behavior.n_modules, old.shape[1]))
        for k, j in enumerate(renumber):
            if j >= 0 and k < old.shape[0]:
                weights[j] = old[k]
        self.hebbian.load_state_dict({"weights": weights})

    def _rebuild_behavior_net(self) -> None:
        """B afresh: every stored frame trained, in trial order, under its trial's module
        now, as the behaviour learner's ``trial_modules(likeliest=True)`` says."""
        self.behavior_net = plugins.build("categorizer", self.config["behavior_categorizer"],
                                          key_path="learner.behavior_categorizer",
                                          dim=self.features.dim)
        taught = self.behavior.trial_modules(likeliest=True)
        for (frames, _), module in zip(self._trial_store, taught):
            for x in frames if module >= 0 else ():
                self.behavior_net.train(x, module)

    def _capture(self, x: np.ndarray) -> None:
        """A frame in which the object was found: keep it for B; D in capture mode."""
        self._trial_features.append(np.asarray(x, dtype=np.float64))
        if getattr(self.hebbian, "learn_on", "label") == "capture":
            b = self.behavior_net.classify(x)
            lab = self.label_net.classify(x)
            if b is not None and lab is not None:
                self.hebbian.resize(self.behavior.n_modules, len(self.words))
                self.hebbian.update(int(b[0]), int(lab[0]))

    # ----------------------------------------------------------------- labels
    def teach_label(self, word: str, rgb: np.ndarray) -> bool:
        """The caregiver names the object in ``rgb`` (C; D when learn_on = label).

        Returns False (and learns nothing) when no object is found in the frame.
        """
        percept = self.perception.perceive(rgb)
        if not percept.found:
            return False
        if word not in self.words:
            self.words.append(word)
        n = self.words.index(word)
        self.label_net.ensure_categories(len(self.words))
        self.label_net.train(percept.features, n)
        self.hebbian.resize(self.behavior.n_modules, len(self.words))
        if getattr(self.hebbian, "learn_on", "label") == "label":
            b = self.behavior_net.classify(percept.features)
            if b is not None:
                self.hebbian.update(int(b[0]), n)
        self.labels_given += 1
        return True

    def answer(self, rgb: np.ndarray) -> Answer:
        """Name the object in view by the label association policy (section 2.6)."""
        return self.answer_percept(self.perception.perceive(rgb))

    def answer_percept(self, percept: Percept) -> Answer:
        """:meth:`answer` for a frame already perceived (perception is deterministic, so a
        node may keep the percepts of images it is asked about again, such as test images)."""
        if not percept.found:
            return Answer(None, "none", None, 0.0, None, 0.0, 0.0, found=False)
        x = percept.features
        behavior_outputs = self.behavior_net.outputs(x)
        label_outputs = self.label_net.outputs(x)
        b = self.behavior_net.best_of(behavior_outputs)
        lab = self.label_net.best_of(label_outputs)
        self.hebbian.resize(self.behavior.n_modules, len(self.words))
        decision = self.policy.decide(b, lab, self.hebbian)
        word = None if decision.label is None else self.words[int(decision.label)]
        return Answer(word=word, path=decision.path, behavior=decision.behavior,
                      behavior_output=float(decision.behavior_output),
                      label=None if decision.label is None else int(decision.label),
                      label_output=float(decision.label_output),
                      hebbian_weight=float(decision.hebbian_weight),
                      behavior_outputs=[float(v) for v in behavior_outputs],
                      label_outputs=[float(v) for v in label_outputs])

    # ----------------------------------------------------------------- status
    def status(self) -> dict[str, Any]:
        s = self.last_summary
        n = int(self.behavior.n_modules)
        self.hebbian.resize(n, len(self.words))
        return {
            "n_modules": n,
            "selected_module": -1 if s is None else s.module,
            "reliability": [] if s is None else s.reliability,
            "action_value_error": [] if s is None else s.action_value_error,
            "labels": list(self.words),
            "hebbian": np.asarray(self.hebbian.weights, dtype=np.float64).tolist(),
            "trials_done": self.trials_done,
            "labels_given": self.labels_given,
        }

    # ------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        return {
            "format": CHECKPOINT_FORMAT,
            "seed": self.seed,
            "config": self.config,
            "behavior": self.behavior.state_dict(),
            "behavior_net": self.behavior_net.state_dict(),
            "label_net": self.label_net.state_dict(),
            "hebbian": self.hebbian.state_dict(),
            "words": list(self.words),
            "trials_done": self.trials_done,
            "labels_given": self.labels_given,
            "meta": dict(self.meta),
            "in_trial": self.in_trial,
            "state": self._state,
            "look": self._look,
            "trial_features": (np.stack(self._trial_features) if self._trial_features
                               else np.zeros((0, self.features.dim))),
            "trial_rewards": list(self._trial_rewards),
            "trial_actions": list(self._trial_actions),
            "trial_states": list(self._trial_states),
            "last_summary": None if self.last_summary is None else asdict(self.last_summary),
            "trial_store": [{"frames": frames, "look": look} for frames, look in self._trial_store],
        }

    def load_state_dict(self, d: dict[str, Any]) -> None:
        if d.get("format") != CHECKPOINT_FORMAT:
            raise CheckpointError(f"checkpoint format {d.get('format')!r}, expected "
                                  f"{CHECKPOINT_FORMAT}")
        self.behavior.load_state_dict(d["behavior"])
        self.behavior_net.load_state_dict(d["behavior_net"])
        self.label_net.load_state_dict(d["label_net"])
        self.hebbian.load_state_dict(d["hebbian"])
        self.words = list(d["words"])
        self.trials_done = int(d["trials_done"])
        self.labels_given = int(d["labels_given"])
        self.meta = dict(d["meta"])
        self.in_trial = bool(d["in_trial"])
        self._state = int(d["state"])
        self._look = None if d["look"] is None else int(d["look"])
        self._trial_features = [np.asarray(r) for r in np.asarray(d["trial_features"])]
        self._trial_rewards = [float(v) for v in d["trial_rewards"]]
        self._trial_actions = [int(v) for v in d["trial_actions"]]
        self._trial_states = [int(v) for v in d["trial_states"]]
        self.last_summary = None if d["last_summary"] is None else TrialSummary(**d["last_summary"])
        self._trial_store = [(np.asarray(e["frames"], dtype=np.float64).reshape(
            -1, self.features.dim), int(e["look"])) for e in d["trial_store"]]

    def save(self, directory: str | Path) -> Path:
        """Write a checkpoint atomically (write, flush, fsync, rename) into ``directory``.

        The checkpoint it replaces is kept as ``previous.json`` if it was good
        (see :func:`save_tree`).
        """
        return save_tree(self.state_dict(), Path(directory))

    @classmethod
    def load(cls, directory: str | Path, *, name: str = CURRENT) -> Learner:
        """A learner that behaves exactly as the one saved in ``directory``.

        Args:
            directory: the checkpoint directory.
            name: ``state.json`` (the last checkpoint) or ``previous.json`` (the one before).

        Raises:
            CheckpointError: the checkpoint is missing, truncated or corrupted (it is
                refused, never repaired; the message says whether a good previous
                checkpoint is there).
        """
        d = load_tree(Path(directory), name=name)
        try:
            learner = cls(d["config"], d["seed"])
            learner.load_state_dict(d)
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as e:
            # checksums match but the content does not fit a learner (written by
            # other code, or edited with the digests recomputed)
            raise CheckpointError(f"{Path(directory) / name}: the checkpoint does not fit "
                                  f"a learner ({type(e).__name__}: {str(e)[:80]})") from e
        return learner


# ---------------------------------------------------------------- checkpoint I/O
# A checkpoint is two files: ``state.json`` (the tree, with every numpy array
# replaced by {"__array__": key}) and ``arrays-<sha>.npz`` (the arrays). No pickle:
# arrays are loaded with allow_pickle=False; object arrays cannot be saved.
# ``state.json`` carries the SHA-256 of its arrays file so a torn pair is refused.
# ``previous.json`` (and its arrays file) is the checkpoint before the last one.

def _nearest(frames: list[np.ndarray], stored: np.ndarray) -> float:
    """The chi-square distance (eq. 14) between the nearest of ``frames`` and of the
    stored frames ``(F, D)`` (inf: none stored)."""
    if not len(stored):
        return math.inf
    return min(float(chi_square_to_many(x, stored).min()) for x in frames)


def _split(tree: Any, packed: dict[str, list], path: str) -> Any:
    """The JSON skeleton of ``tree``; its arrays go into ``packed`` (see :func:`_packed`).

    Each array becomes ``{"__slice__": [key, offset, shape]}``: a stretch of the one
    flat array that holds every array of its dtype, so a checkpoint's arrays file has
    a few entries, not one per array (a zip member each would be most of a save's time).
    """
    if isinstance(tree, np.ndarray):
        if tree.dtype == object:
            raise CheckpointError(f"refusing to save an object array at {path}")
        entry = packed.setdefault(tree.dtype.str, [f"p{len(packed)}", [], 0])
        ref = [entry[0], entry[2], list(tree.shape)]
        # memory order kept as np.save keeps it: results may depend on it
        order = "F" if tree.flags.f_contiguous and not tree.flags.c_contiguous else "C"
        entry[1].append(tree.ravel(order=order))
        entry[2] += tree.size
        return {"__slice__": ref + ["F"] if order == "F" else ref}
    if isinstance(tree, dict):
        return {str(k): _split(v, packed, f"{path}/{k}") for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return [_split(v, packed, f"{path}/{i}") for i, v in enumerate(tree)]
    if isinstance(tree, np.generic):
        return tree.item()
    return tree


def _packed(packed: dict[str, list]) -> dict[str, np.ndarray]:
    """The flat array of each dtype that :func:`_split` collected, by key."""
    return {key: np.concatenate(parts) for key, parts, _ in packed.values()}


def _join(tree: Any, arrays) -> Any:
    if isinstance(tree, dict):
        if set(tree) == {"__slice__"}:
            key, offset, shape, *order = tree["__slice__"]
            flat = arrays[key]
            size = math.prod(shape)
            if not isinstance(offset, int) or offset < 0 or offset + size > flat.size:
                raise ValueError(f"slice {offset}+{size} outside {key} of {flat.size}")
            order = "F" if order == ["F"] else "C"
            return flat[offset:offset + size].reshape(shape, order=order).copy(order=order)
        if set(tree) == {"__array__"}:  # a checkpoint written one array to a zip member
            return arrays[tree["__array__"]]
        return {k: _join(v, arrays) for k, v in tree.items()}
    if isinstance(tree, list):
        return [_join(v, arrays) for v in tree]
    return tree


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _keep_as(current: Path, previous: Path, data: bytes) -> None:
    """Make ``previous`` the file ``current`` is (whose bytes are ``data``), atomically.

    A hard link to the written, fsynced file: nothing is written again. Where the
    file system has no hard links, a copy written as :func:`_atomic_write` does.
    """
    tmp = previous.with_name(f".{previous.name}.tmp{os.getpid()}")
    try:
        tmp.unlink(missing_ok=True)
        os.link(current, tmp)
    except OSError:
        _atomic_write(previous, data)
        return
    os.replace(tmp, previous)


def save_tree(tree: dict[str, Any], directory: Path) -> Path:
    """Save a state tree as ``state.json`` + ``arrays-<sha>.npz``, atomically.

    The checkpoint being replaced becomes ``previous.json`` (its arrays file is
    kept) when it verifies; a damaged one is never rotated in, so the previous
    good checkpoint survives a corrupted current one. At any moment a crash
    leaves ``state.json`` naming a complete, checksummed arrays file.
    """
    import hashlib
    import io

    directory.mkdir(parents=True, exist_ok=True)
    packed: dict[str, list] = {}
    skeleton = _split(tree, packed, "")
    buf = io.BytesIO()
    np.savez(buf, **_packed(packed))
    blob = buf.getvalue()
    digest = hashlib.sha256(blob).hexdigest()
    # The arrays go first under a name tied to the whole checkpoint (two generations
    # never share a file: damage to one leaves the other whole); state.json, renamed
    # last, is what makes the new checkpoint current.
    whole = _whole_digest(digest, skeleton)
    name = f"arrays-{whole[:16]}.npz"
    _atomic_write(directory / name, blob)
    meta = {"arrays": name, "sha256": digest, "tree": skeleton, "digest": whole}
    text = json.dumps(meta).encode()
    current = directory / CURRENT
    if current.exists():
        try:
            _verified_meta(directory, CURRENT)
            old = current.read_bytes()
        except CheckpointError:
            old = None  # keep the previous good one instead of a damaged one
        if old is not None and old != text:
            _keep_as(current, directory / PREVIOUS, old)
    _atomic_write(current, text)
    keep = {meta["arrays"]}
    try:
        keep.add(json.loads((directory / PREVIOUS).read_text())["arrays"])
    except (OSError, ValueError, KeyError, TypeError):
        pass
    for stale in directory.glob("arrays-*.npz"):
        if stale.name not in keep:
            stale.unlink(missing_ok=True)
    for tmp in directory.glob(".*.tmp*"):
        tmp.unlink(missing_ok=True)  # left by a writer killed mid-write
    return current


_ARRAYS_NAME = re.compile(r"arrays-[0-9a-f]{16}\.npz")
#: Largest ``state.json`` read (a real one is a few hundred kB).
MAX_STATE_BYTES = 64 << 20


def _whole_digest(arrays_sha256: str, skeleton: Any) -> str:
    """SHA-256 of the whole checkpoint: the arrays' digest and the JSON tree, canonical."""
    import hashlib

    text = json.dumps([arrays_sha256, skeleton], sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _verified_meta(directory: Path, name: str) -> dict[str, Any]:
    """The parsed ``name`` of a checkpoint whose digests match its arrays and its tree.

    ``sha256`` covers the arrays file, ``digest`` the arrays' digest and the JSON tree
    together: an edit anywhere (an RNG state, a counter) is refused. A digest detects
    damage, not a forger who can write the directory (docs/security.md).
    """
    import hashlib

    state = directory / name
    try:
        if state.stat().st_size > MAX_STATE_BYTES:
            raise ValueError(f"larger than {MAX_STATE_BYTES} bytes")
        meta = json.loads(state.read_text())
        if not isinstance(meta, dict):
            raise TypeError("not a JSON object")
        arrays_name = meta["arrays"]
        if not isinstance(arrays_name, str) or not _ARRAYS_NAME.fullmatch(arrays_name):
            raise TypeError(f"bad arrays file name {str(arrays_name)[:40]!r}")
        blob = (directory / arrays_name).read_bytes()
    except FileNotFoundError as e:
        raise CheckpointError(f"{state}: incomplete checkpoint "
                              f"({e.filename} missing)") from e
    except (ValueError, KeyError, TypeError) as e:  # JSON and Unicode errors are ValueErrors
        raise CheckpointError(f"{state}: corrupted or truncated checkpoint "
                              f"({type(e).__name__}: {str(e)[:80]})") from e
    except OSError as e:
        raise CheckpointError(f"{state}: unreadable checkpoint ({e.strerror})") from e
    if hashlib.sha256(blob).hexdigest() != meta.get("sha256"):
        raise CheckpointError(f"{directory / arrays_name}: checksum mismatch "
                              "(truncated or corrupted checkpoint)")
    if meta.get("digest") != _whole_digest(meta["sha256"], meta.get("tree")):
        raise CheckpointError(f"{state}: checksum mismatch of its JSON tree (edited or "
                              "corrupted checkpoint, or one written before the tree was "
                              "checksummed)")
    meta["_blob"] = blob
    return meta


def describe_checkpoint(directory: Path, name: str = CURRENT) -> str | None:
    """``"after 12 trials and 3 labels"`` for a good checkpoint, None if it is damaged or absent."""
    try:
        tree = load_tree(directory, name=name, _hint=False)
    except CheckpointError:
        return None
    return f"after {tree.get('trials_done')} trials and {tree.get('labels_given')} labels"


def load_tree(directory: Path, *, name: str = CURRENT, _hint: bool = True) -> dict[str, Any]:
    """Load a state tree saved by :func:`save_tree`.

    Args:
        directory: the checkpoint directory.
        name: ``state.json`` (default) or ``previous.json``.

    Raises:
        CheckpointError: missing, truncated or corrupted; the message names the
            file and says whether the previous checkpoint is good, and how to use it.
    """
    import io

    state = directory / name
    if not state.exists():
        raise CheckpointError(f"{directory}: no checkpoint ({state} missing)")
    try:
        meta = _verified_meta(directory, name)
        try:
            with np.load(io.BytesIO(meta["_blob"]), allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
        except Exception as e:  # a damaged npz raises many kinds of errors
            raise CheckpointError(f"{directory / meta['arrays']}: unreadable arrays "
                                  f"({e})") from e
        try:
            return _join(meta["tree"], arrays)
        except KeyError as e:
            raise CheckpointError(f"{state}: inconsistent checkpoint (array {e} "
                                  "missing)") from e
        except (TypeError, AttributeError, ValueError) as e:
            raise CheckpointError(f"{state}: inconsistent checkpoint ({str(e)[:80]})") from e
    except CheckpointError as e:
        if not _hint or name != CURRENT:
            raise
        previous = describe_checkpoint(directory, PREVIOUS)
        hint = ("; no good previous checkpoint" if previous is None else
                f"; refused; the previous good checkpoint ({previous}) is kept in "
                f"{directory / PREVIOUS}: to continue from it, rename it to {CURRENT}")
        raise CheckpointError(f"{e}{hint}") from e
