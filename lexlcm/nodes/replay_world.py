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

Uses: offline analysis of a run, and regression tests
(``tests/test_replay_world.py``: a replayed run reproduces the recorded module
assignments).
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
    steps: list[tuple[camera_frame_t, step_result_t]] = field(default_factory=list)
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
        trials[trial_id].steps = [(frames[int(s.frame_seq)], s) for s in steps[trial_id]]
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
        return [(CAMERA, copy.copy(frame)), (STEP_RESULT, copy.copy(recorded))]


def replay_trials(trials: list[RecordedTrial], learner_node: Any, *, timeout_s: float = 30.0
                  ) -> list[int]:
    """Play every recorded trial to a learner node sharing a ``memq://`` LCM with a LogWorld.

    Returns the module the learner chose for each trial, in order.
    """
    node = learner_node.node
    conductor = Requester(node, WORLD_CONTROL, TRIAL_EVENT, trial_event_t, timeout_s=timeout_s,
                          retries=0, reply_seq_field="control_seq")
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
