"""A recorded world: the learner runs against a log of a world's channels.

:class:`LogWorld` reads an LCM log of a run (``lexlcm run --record`` writes
``run.lcmlog``) and answers WORLD_CONTROL and ACTION exactly as the world did
when it was recorded: START_TRIAL with the trial's recorded first frame and
START event, each ACTION with the recorded after-action frame and STEP_RESULT.
It honours the same channel contract (PROTOCOL.md) and the same idempotent
request/reply as the live world, so a learner cannot tell it from one.

A fresh learner with the recorded config and seed takes the same decisions as
the recorded one, so it asks for the recorded actions; any action that differs
is counted in ``divergences`` (and answered with the recorded outcome anyway,
so that the replay runs to the end and reports how far it agrees).

:func:`read_recorded_run` adds the caregiver's side: the labels it gave and
the label queries it asked, in the order of the log, with the answers the
recorded learner gave. :func:`replay_run` plays trials, labels and queries to
a fresh learner in that order and compares: actions, module per trial, and
each answer's word. Queries recorded without pixels (``lexlcm run --record``
leaves the images out; later queries name an image by digest) get their
pixels from the run's ``test_images.npz``, which also gives the true word of
each image, so the replay reports the labelling success of both learners.
``lexlcm replay --as-world LOG`` is the command (``docs/tools.md``).

Uses: offline analysis of a run, and regression tests
(``tests/test_replay_world.py``: a replayed run reproduces the recorded module
assignments and answers).
"""

from __future__ import annotations

import copy
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lexlcm.bus.node import (
    ACTION,
    CAMERA,
    LABEL,
    LABEL_ANSWER,
    LABEL_BATCH_ANSWER,
    LABEL_BATCH_QUERY,
    LABEL_QUERY,
    LEARNER_STATUS,
    STEP_RESULT,
    TRIAL_EVENT,
    WORLD_CONTROL,
    Node,
    Replier,
    Requester,
)
from lexlcm.bus.transport import decode_exact
from lexlcm.errors import LexlcmError
from lexlcm.msgs import (
    action_t,
    camera_frame_t,
    label_answer_t,
    label_batch_answer_t,
    label_batch_query_t,
    label_query_t,
    label_t,
    learner_status_t,
    step_result_t,
    trial_event_t,
    world_control_t,
)


@dataclass
class RecordedTrial:
    """One trial as the world played it."""

    start: trial_event_t
    first_frame: camera_frame_t
    #: each step's after-action frame (None: the step lost the object and named none)
    steps: list[tuple[camera_frame_t | None, step_result_t]] = field(default_factory=list)
    #: the module the recorded learner reported for the trial (LEARNER_STATUS)
    module: int | None = None
    n_modules: int | None = None


def read_recorded_trials(log: str | Path, prefix: str = "") -> list[RecordedTrial]:
    """The trials of a recorded run, in the order they were played.

    Args:
        log: an LCM log of the run.
        prefix: the run's channel prefix (``lcm.prefix`` in its config.yaml).
    """
    from lexlcm.tools.logtools import iter_log

    types = {TRIAL_EVENT: trial_event_t, CAMERA: camera_frame_t, STEP_RESULT: step_result_t,
             LEARNER_STATUS: learner_status_t}
    frames: dict[int, camera_frame_t] = {}
    trials: dict[int, RecordedTrial] = {}
    order: list[int] = []
    steps: dict[int, list[step_result_t]] = defaultdict(list)
    seen_steps: set[tuple[int, int]] = set()
    for event in iter_log(log):
        if not event.channel.startswith(prefix):
            continue
        channel = event.channel[len(prefix):]
        if channel not in types:
            continue
        try:
            msg = decode_exact(types[channel], event.data)
        except LexlcmError:
            continue  # a malformed message in the log is no part of the world's play
        if channel == CAMERA:
            frames[int(msg.frame_seq)] = msg
        elif channel == TRIAL_EVENT and msg.event == trial_event_t.START:
            if msg.trial_id not in trials:  # a retried command is answered twice
                trials[msg.trial_id] = RecordedTrial(msg, frames[int(msg.first_frame_seq)])
                order.append(int(msg.trial_id))
        elif channel == STEP_RESULT and msg.status == step_result_t.STATUS_OK:
            if (msg.trial_id, msg.seq) not in seen_steps:  # retries answered from memory
                seen_steps.add((msg.trial_id, msg.seq))
                steps[int(msg.trial_id)].append(msg)
        elif channel == LEARNER_STATUS and msg.last_trial_id in trials:
            trial = trials[msg.last_trial_id]
            if trial.module is None and msg.trials_done > 0:
                trial.module, trial.n_modules = int(msg.selected_module), int(msg.n_modules)
    for trial_id in order:
        # a step that lost the object may name no frame (frame_seq -1)
        trials[trial_id].steps = [(frames.get(int(s.frame_seq)), s) for s in steps[trial_id]]
    return [trials[t] for t in order]


class LogWorld:
    """Answers a learner from recorded trials (see the module docstring).

    Args:
        trials: from :func:`read_recorded_trials`.
        node: the node to answer on.
    """

    def __init__(self, trials: list[RecordedTrial], node: Node):
        self.trials = {t.start.trial_id: t for t in trials}
        self.node = node
        self.current: RecordedTrial | None = None
        self.next_step = 0
        self.divergences = 0
        self.exhausted = 0
        self.control = Replier(node, WORLD_CONTROL, world_control_t, TRIAL_EVENT, self._on_control,
                               reply_seq_field="control_seq")
        self.actions = Replier(node, ACTION, action_t, STEP_RESULT, self._on_action)

    def _on_control(self, msg: world_control_t) -> Any:
        if msg.command in (world_control_t.PREPARE_TRIAL, world_control_t.PREPARE_PRESENT):
            return None  # a hint, never answered: a recording needs no setting up
        if msg.command == world_control_t.START_TRIAL and msg.trial_id in self.trials:
            self.current = self.trials[msg.trial_id]
            self.next_step = 0
            return [(CAMERA, copy.copy(self.current.first_frame)),
                    (TRIAL_EVENT, copy.copy(self.current.start))]
        event = trial_event_t()
        event.event = trial_event_t.REFUSED if msg.command == world_control_t.START_TRIAL \
            else trial_event_t.RESET_DONE
        event.trial_id = msg.trial_id
        event.detail = "not in the log" if event.event == trial_event_t.REFUSED else ""
        return event

    def _on_action(self, msg: action_t) -> Any:
        trial = self.current
        if trial is None or msg.trial_id != trial.start.trial_id \
                or self.next_step >= len(trial.steps):
            self.exhausted += 1
            result = step_result_t()
            result.trial_id = msg.trial_id
            result.status = step_result_t.STATUS_NO_TRIAL
            result.frame_seq = -1
            return result
        frame, recorded = trial.steps[self.next_step]
        self.next_step += 1
        if recorded.action != msg.action:
            self.divergences += 1
        if frame is None:
            return copy.copy(recorded)
        return [(CAMERA, copy.copy(frame)), (STEP_RESULT, copy.copy(recorded))]


def replay_trials(trials: list[RecordedTrial], learner_node: Any, *, timeout_s: float = 30.0,
                  conductor: Requester | None = None) -> list[int]:
    """Play every recorded trial to a learner node sharing a ``memq://`` LCM with a LogWorld.

    Returns the module the learner chose for each trial, in order.
    """
    node = learner_node.node
    if conductor is None:
        conductor = Requester(node, WORLD_CONTROL, TRIAL_EVENT, trial_event_t,
                              timeout_s=timeout_s, retries=0, reply_seq_field="control_seq")
    modules = []
    for trial in trials:
        command = world_control_t()
        command.command = world_control_t.START_TRIAL
        command.trial_id = trial.start.trial_id
        command.trial_index = trial.start.trial_index
        command.object_name = trial.start.object_name
        conductor.request(command)
        deadline = node.clock() + timeout_s
        while learner_node.learner.meta["last_trial_id"] < trial.start.trial_id:
            if node.clock() > deadline:
                raise LexlcmError(f"the learner did not finish trial {trial.start.trial_id}")
            node.spin_once(0.01)
            learner_node.serve_once()
        modules.append(int(learner_node.learner.last_summary.module))
    return modules


# ---------------------------------------------------------------------- the caregiver's side

@dataclass
class RecordedRun:
    """A recorded run as the world and the caregiver played it.

    Attributes:
        trials: the world's trials (:func:`read_recorded_trials`).
        script: ``("trial", trial_id)``, ``("label", label_t)`` and
            ``("query", (label_query_t, key))`` in the order the log has them (first
            copies only: retries are left out); a LABEL_BATCH_QUERY is one query per
            image it names, each a digest-only ``label_query_t``.
        answers: the recorded learner's answer per query key: ``query_id`` for a
            LABEL_ANSWER, ``(query_id, i)`` for the i-th answer of a LABEL_BATCH_ANSWER.
        frames: the camera frames the labels name, by frame seq.
    """

    trials: list[RecordedTrial]
    script: list[tuple[str, Any]]
    answers: dict[Any, label_answer_t]
    frames: dict[int, camera_frame_t]


def read_recorded_run(log: str | Path, prefix: str = "") -> RecordedRun:
    """Trials, labels, queries and answers of a recorded run (see :class:`RecordedRun`)."""
    from lexlcm.bus.conversions import query_to_msg
    from lexlcm.tools.logtools import iter_log

    trials = read_recorded_trials(log, prefix)
    types = {TRIAL_EVENT: trial_event_t, LABEL: label_t, LABEL_QUERY: label_query_t,
             LABEL_ANSWER: label_answer_t, LABEL_BATCH_QUERY: label_batch_query_t,
             LABEL_BATCH_ANSWER: label_batch_answer_t, CAMERA: camera_frame_t}
    script: list[tuple[str, Any]] = []
    answers: dict[Any, label_answer_t] = {}
    batches: set[int] = set()
    frames: dict[int, camera_frame_t] = {}
    started: set[int] = set()
    labels: set[int] = set()
    queries: set[int] = set()
    label_frames: set[int] = set()
    for event in iter_log(log):
        channel = event.channel[len(prefix):] if event.channel.startswith(prefix) else None
        if channel not in types:
            continue
        try:
            msg = decode_exact(types[channel], event.data)
        except LexlcmError:
            continue
        if channel == CAMERA:
            frames[int(msg.frame_seq)] = msg
        elif channel == TRIAL_EVENT and msg.event == trial_event_t.START \
                and msg.trial_id not in started:
            started.add(int(msg.trial_id))
            script.append(("trial", int(msg.trial_id)))
        elif channel == LABEL and msg.seq not in labels:
            labels.add(int(msg.seq))
            label_frames.add(int(msg.frame_seq))
            script.append(("label", msg))
        elif channel == LABEL_QUERY and msg.query_id not in queries:
            queries.add(int(msg.query_id))
            script.append(("query", (msg, int(msg.query_id))))
        elif channel == LABEL_BATCH_QUERY and msg.query_id not in batches:
            batches.add(int(msg.query_id))
            script += [("query", (query_to_msg(None, 0, digest=digest), (int(msg.query_id), i)))
                       for i, digest in enumerate(msg.image_digests)]
        elif channel == LABEL_ANSWER:
            answers.setdefault(int(msg.query_id), msg)
        elif channel == LABEL_BATCH_ANSWER:
            for i, answer in enumerate(msg.answers):
                answers.setdefault((int(msg.query_id), i), answer)
    return RecordedRun(trials=trials, script=script, answers=answers,
                       frames={k: v for k, v in frames.items() if k in label_frames})


@dataclass
class ReplayReport:
    """What a replay of a recorded run found (:func:`replay_run`).

    Attributes:
        trials: trials replayed.
        action_divergences: actions that differed from the recorded ones.
        exhausted: actions asked for beyond a trial's recorded steps.
        module_divergences: trials whose module differs from the recorded one.
        labels: labels taught.
        queries: queries answered.
        answer_divergences: answers whose word or path differ from the recorded answer.
        no_pixels: queries left out: no pixels in the log nor in the test images.
        success_recorded, success_replayed: share of the answered queries whose word
            is the image's true word (``None`` without test images).
    """

    trials: int = 0
    action_divergences: int = 0
    exhausted: int = 0
    module_divergences: int = 0
    labels: int = 0
    queries: int = 0
    answer_divergences: int = 0
    no_pixels: int = 0
    success_recorded: float | None = None
    success_replayed: float | None = None

    @property
    def divergences(self) -> int:
        """Every difference found: actions, modules and answers."""
        return self.action_divergences + self.module_divergences + self.answer_divergences


def index_test_images(path: str | Path) -> dict[str, tuple[Any, str]]:
    """``digest -> (rgb, true word)`` of a run's ``test_images.npz``."""
    import numpy as np

    from lexlcm.bus.conversions import image_digest

    with np.load(path) as data:
        images, words = data["images"], data["labels"]
        return {image_digest(np.ascontiguousarray(img).tobytes()): (img, str(word))
                for img, word in zip(images, words)}


def replay_run(run: RecordedRun, learner_node: Any, world: LogWorld, *,
               test_images: dict[str, tuple[Any, str]] | None = None,
               timeout_s: float = 30.0) -> ReplayReport:
    """Play a recorded run's trials, labels and queries, in order, to a fresh learner.

    ``learner_node`` and ``world`` share one ``memq://`` LCM (as in
    :func:`replay_trials`).
    """
    from lexlcm.bus.conversions import query_to_msg

    node = learner_node.node
    conductor = Requester(node, WORLD_CONTROL, TRIAL_EVENT, trial_event_t, timeout_s=timeout_s,
                          retries=0, reply_seq_field="control_seq")
    asker = Requester(node, LABEL_QUERY, LABEL_ANSWER, label_answer_t, timeout_s=timeout_s,
                      retries=0, seq_field="query_id", reply_seq_field="query_id")
    trials = {t.start.trial_id: t for t in run.trials}
    report = ReplayReport()
    truth_recorded: list[bool] = []
    truth_replayed: list[bool] = []
    for kind, item in run.script:
        if kind == "trial":
            trial = trials.get(item)
            if trial is None:
                continue
            modules = replay_trials([trial], learner_node, timeout_s=timeout_s, conductor=conductor)
            report.trials += 1
            if trial.module is not None and modules[0] != trial.module:
                report.module_divergences += 1
        elif kind == "label":
            frame = run.frames.get(int(item.frame_seq))
            if frame is not None:
                node.publish(CAMERA, copy.copy(frame))
            node.publish(LABEL, copy.copy(item))
            deadline = node.clock() + timeout_s
            while int(item.seq) not in learner_node.learner.meta["label_seqs"]:
                if node.clock() > deadline:
                    raise LexlcmError(f"the learner did not learn label {item.seq} "
                                      f"({item.word!r})")
                node.spin_once(0.01)
                learner_node.serve_once()
            report.labels += 1
        else:
            asked, key = item
            recorded = run.answers.get(key)
            digest = asked.image_digest
            known = test_images.get(digest) if test_images and digest else None
            if asked.frame.data:
                query = copy.copy(asked)
            elif known is not None:
                query = query_to_msg(known[0], 0, digest=digest)
            else:
                report.no_pixels += 1
                continue
            answer = asker.request(query)
            report.queries += 1
            if recorded is not None and (recorded.word, recorded.path) != (answer.word,
                                                                          answer.path):
                report.answer_divergences += 1
            if known is not None:
                truth_replayed.append(answer.word == known[1])
                if recorded is not None:
                    truth_recorded.append(recorded.word == known[1])
    report.action_divergences = world.divergences
    report.exhausted = world.exhausted
    if truth_replayed:
        report.success_replayed = sum(truth_replayed) / len(truth_replayed)
    if truth_recorded:
        report.success_recorded = sum(truth_recorded) / len(truth_recorded)
    return report


def replay_as_world(log: str | Path, *, config_path: str | Path | None = None,
                    test_images_path: str | Path | None = None) -> ReplayReport:
    """Re-run a fresh learner against a recorded run (``lexlcm replay --as-world LOG``).

    Args:
        log: the run's LCM log.
        config_path: the run's config (default: ``config.yaml`` next to the log),
            which names its seed and channel prefix.
        test_images_path: the run's test images (default: ``test_images.npz`` next
            to the log, if there).
    """
    import lcm

    from lexlcm.config.loader import load_config
    from lexlcm.errors import ConfigError
    from lexlcm.nodes.learner import LearnerNode

    log = Path(log)
    config_path = Path(config_path) if config_path is not None else log.parent / "config.yaml"
    if not config_path.exists():
        raise ConfigError(f"{config_path} not found: give the recorded run's config with "
                          f"--config", key_path="--config")
    config = load_config(config_path)
    if test_images_path is None and (log.parent / "test_images.npz").exists():
        test_images_path = log.parent / "test_images.npz"
    images = index_test_images(test_images_path) if test_images_path is not None else None
    run = read_recorded_run(log, config.data["lcm"]["prefix"])
    shared = lcm.LCM("memq://")
    world = LogWorld(run.trials, Node("log-world", lc=shared, url="memq://",
                                      heartbeat_period_s=None))
    learner = LearnerNode(config, out=None, node=Node("learner", lc=shared, url="memq://",
                                                      heartbeat_period_s=None))
    return replay_run(run, learner, world, test_images=images)


def replay_main(args: Any) -> int:
    """``lexlcm replay``: ``--as-world`` re-runs a learner; otherwise the log goes on the bus."""
    if not getattr(args, "as_world", False):
        from lexlcm.tools.logtools import replay_main as replay_onto_bus

        return replay_onto_bus(args)
    report = replay_as_world(args.log, config_path=args.config)

    def share(value: float | None) -> str:
        return "-" if value is None else f"{value:.2f}"

    print(f"trials {report.trials}: {report.action_divergences} actions and "
          f"{report.module_divergences} modules differ ({report.exhausted} actions beyond "
          f"the recording)")
    print(f"labels {report.labels}, queries {report.queries}: {report.answer_divergences} "
          f"answers differ ({report.no_pixels} queries without pixels left out)")
    print(f"labelling success: recorded {share(report.success_recorded)}, replayed "
          f"{share(report.success_replayed)}")
    print(f"divergences: {report.divergences}")
    return 0 if report.divergences == 0 else 1
