"""``lexlcm caregiver``: the experiment conductor of sections 3.3-3.5.

Scripted (``caregiver.mode: auto``), it runs the paper's three phases against any
world that honours PROTOCOL.md:

1. behaviour learning: START_TRIAL for each object of the phase-1 schedule, and waits
   for the learner's LEARNER_STATUS naming the trial;
2. label teaching: PRESENT each training object, then LABEL its word about the frame
   the world reports, in random order, ``phase2_repetitions`` times each;
3. new objects: START_TRIAL with the new objects, and before the first trial and after
   every ``evaluate_every`` trials, LABEL_QUERY every test image and score the answers.

It writes ``events.jsonl`` (every trial, label and evaluation) and ``summary.json``
into its output directory. Its heartbeat carries the progress (``state`` is a line
such as ``phase 1 trial 12/60 modules 3``; counter ``progress`` counts steps done).

Interactive (``--interactive``, for the real robot) a human plays the caregiver: the
node asks on the terminal for the object in view and the word, and forwards them.

Reliability (issue 7, docs/reliability.md). The caregiver is the one that starts a
trial again when it was interrupted: when the learner reports that it gave the
trial up (``abandoned trial T start C``: the world restarted or stopped answering)
or when the learner itself restarted (from its checkpoint), it starts trial T
again with a new command; the world draws the trial's start from the seed and
the trial's index, so it is the same trial. Every request is re-sent with the
same seq until answered (a world or learner that is restarting is waited out for
``lcm.peer_wait_s``); a START or PRESENT whose frame the learner did not get is
repeated with the same seq, which the world answers from memory. On resume, events
that the learner's checkpoint does not contain (it was restored from an older
checkpoint) are dropped from ``events.jsonl`` and done again.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from collections import Counter, defaultdict
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

import numpy as np

from lexlcm.bus import conversions as conv
from lexlcm.bus import faults
from lexlcm.bus.node import (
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
    HeartbeatMonitor,
    Node,
)
from lexlcm.config.loader import Config, load_from_args
from lexlcm.errors import ConfigError, LexlcmError, TransportError, shown
from lexlcm.experiment.protocol import (
    phase1_schedule,
    phase2_schedule,
    phase3_schedule,
    read_events,
    summarize,
)
from lexlcm.msgs import (
    camera_frame_t,
    label_answer_t,
    label_batch_answer_t,
    label_t,
    learner_status_t,
    step_result_t,
    trial_event_t,
    world_control_t,
)

log = logging.getLogger("lexlcm.caregiver")

#: trial_index offset of label presentations: their views come from a random stream
#: apart from the trials' (the world seeds each placement by seed and index).
PRESENT_INDEX_BASE = 1_000_000
#: Names the world process beats under (the PyBullet world, the hardware driver).
WORLD_NODE_NAMES = ("world", "hardware_driver")
#: Test images shown to the learner ahead of phase 3 per step result (:meth:`show_ahead`).
SHOWN_AHEAD_PER_STEP = 2
#: Times one trial may be started again before the run gives up.
MAX_TRIAL_STARTS = 20


class Caregiver:
    """The conductor. ``run()`` performs the whole experiment.

    Args:
        config: the resolved config.
        out: results directory (events.jsonl, summary.json).
        node: an existing node (tests); default opens one from the config.
        ask: the terminal prompt (interactive mode); default ``input``.
    """

    def __init__(self, config: Config, out: Path, node: Node | None = None,
                 ask: Callable[[str], str] = input):
        self.config = config
        self.exp = config.data["experiment"]
        self.cg = config.data["caregiver"]
        lcm_cfg = config.data["lcm"]
        self.out = out
        self.dropper = faults.publish_wrapper_from_config(lcm_cfg, "caregiver")
        self.node = node or Node("caregiver", url=lcm_cfg["url"], prefix=lcm_cfg["prefix"],
                                 heartbeat_period_s=lcm_cfg["heartbeat_period_s"],
                                 publish_wrapper=self.dropper)
        faults.install_dropper(self.node, self.dropper)
        self.ask = ask
        self.request_timeout_s = float(lcm_cfg["request_timeout_s"])
        self.peer_wait_s = float(lcm_cfg["peer_wait_s"])
        self.rng = np.random.default_rng([int(config.data["seed"]), 0xCA5E])
        self.control = faults.PatientRequester(self.node, WORLD_CONTROL, TRIAL_EVENT,
                                               trial_event_t,
                                               timeout_s=self.request_timeout_s,
                                               retries=lcm_cfg["request_retries"],
                                               reply_seq_field="control_seq")
        self.queries = faults.PatientRequester(self.node, LABEL_QUERY, LABEL_ANSWER,
                                               label_answer_t,
                                               timeout_s=self.cg["query_timeout_s"],
                                               retries=lcm_cfg["request_retries"],
                                               seq_field="query_id",
                                               reply_seq_field="query_id")
        self.batch_queries = faults.PatientRequester(self.node, LABEL_BATCH_QUERY,
                                                     LABEL_BATCH_ANSWER, label_batch_answer_t,
                                                     timeout_s=self.cg["query_timeout_s"],
                                                     retries=lcm_cfg["request_retries"],
                                                     seq_field="query_id",
                                                     reply_seq_field="query_id")
        #: digests of the test images the learner has answered about (named by digest after)
        self.images_seen_by_learner: set[str] = set()
        #: the test images, being read (:meth:`test_images`), and those not yet shown ahead
        self.images: Future | None = None
        self.to_show_ahead: list[int] | None = None
        self.monitor = HeartbeatMonitor(self.node, timeout_s=lcm_cfg["peer_timeout_s"])
        self.status: dict[str, Any] | None = None
        self.status_received_at = float("-inf")
        self.trial_ends: dict[int, trial_event_t] = {}
        #: trial id -> steps_in_trial -> the world's step result (duplicates collapse)
        self.steps: dict[int, dict[int, step_result_t]] = defaultdict(dict)
        self.last_frame_seq = -1
        self.node.subscribe(LEARNER_STATUS, learner_status_t, self._on_status, queue="latest")
        self.node.subscribe(TRIAL_EVENT, trial_event_t, self._on_trial_event, queue="deep")
        self.node.subscribe(STEP_RESULT, step_result_t, self._on_step, queue="deep")
        self.progress = 0
        self.counters: Counter[str] = Counter()
        self.node.add_counter_source(lambda: {"progress": self.progress,
                                              **{f"caregiver:{k}": v
                                                 for k, v in self.counters.items()}})
        self.progress_state = ""
        self.label_seq = 0
        self.modules_recorded = 0  # n_modules of the last recorded trial
        self.events_path = out / "events.jsonl"
        self.words = self._object_words()

    # ---------------------------------------------------------------- plumbing
    def _object_words(self) -> dict[str, str]:
        from bullet_world.object_set import load_objects  # YAML only, no simulator

        objects = load_objects(self.config.data["world"].get("objects"))
        names = set(objects.names)
        for key in ("training_objects", "new_objects"):
            for i, name in enumerate(self.exp[key]):
                if name not in names:
                    raise ConfigError(f"unknown object {name!r} (the object set has: "
                                      f"{', '.join(objects.names)})",
                                      source=self.config.origin(f"experiment.{key}"),
                                      key_path=f"experiment.{key}[{i}]")
        return {spec.name: spec.label for spec in objects}

    def _on_status(self, channel: str, msg: learner_status_t) -> None:
        try:
            self.status = conv.status_from_msg(msg)
            self.status_received_at = self.node.clock()
        except LexlcmError as e:
            log.warning("%s", e)

    def _on_trial_event(self, channel: str, msg: trial_event_t) -> None:
        if msg.event == trial_event_t.END:
            self.trial_ends[int(msg.trial_id)] = msg

    def _on_step(self, channel: str, msg: step_result_t) -> None:
        if msg.status == step_result_t.STATUS_OK:
            # keyed by step: a result re-sent for a retry is the same step
            self.steps[int(msg.trial_id)][int(msg.steps_in_trial)] = msg
            self.show_ahead(SHOWN_AHEAD_PER_STEP)

    def show_ahead(self, n: int) -> None:
        """Show the learner ``n`` test images it has not seen, in LABEL_QUERYs whose answers
        are not waited for; called as a step result comes, when the learner has chosen
        its action and waits for the world's next one.

        The learner keeps what it perceived of each by digest, so the first evaluation
        names them all in one batch query instead of sending 400 images one by one in
        lockstep. The answers are not used: an evaluation asks afresh (an image whose
        answer was lost, or that a restarted learner no longer holds, is sent again then).
        """
        if self.images is None or not self.images.done() or self.images.exception():
            return
        images = self.images.result()
        if self.to_show_ahead is None:
            self.to_show_ahead = [i for i in reversed(range(len(images["digests"])))
                                  if images["digests"][i] not in self.images_seen_by_learner]
        for _ in range(min(n, len(self.to_show_ahead))):
            i = self.to_show_ahead.pop()
            digest = images["digests"][i]
            self.queries.send_ahead(conv.query_to_msg(images["images"][i], 0, digest=digest),
                                    lambda reply, d=digest: self._shown(d, reply))

    def _shown(self, digest: str, reply: label_answer_t) -> None:
        if not reply.image_unknown:
            self.images_seen_by_learner.add(digest)

    def _on_frame(self, channel: str, msg: camera_frame_t) -> None:
        self.last_frame_seq = int(msg.frame_seq)

    def record(self, event: dict[str, Any]) -> None:
        with open(self.events_path, "a") as f:
            f.write(json.dumps(event) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def say(self, state: str) -> None:
        self.progress_state = state
        self.node.state = state
        log.info("%s", state)

    def note(self, problem: str | None) -> None:
        """Add a problem to the progress state (``None``: the problem is over)."""
        state = self.progress_state if problem is None else f"{self.progress_state}: {problem}"
        if state != self.node.state:
            self.node.state = state
            if problem is not None:
                log.warning("%s", problem)

    def wait_for(self, condition: Callable[[], bool], timeout_s: float, what: str, *,
                 required: bool = True) -> None:
        """Spin until ``condition()``; after ``timeout_s`` a TransportError, or with
        ``required=False`` a return as if it held."""
        deadline = self.node.clock() + timeout_s
        while not condition():
            if self.node.stop_requested:
                raise LexlcmError(f"stopped while waiting for {what}")
            if self.node.clock() > deadline:
                if not required:
                    return
                raise TransportError(f"caregiver: timed out after {timeout_s:g} s waiting for "
                                     f"{what}")
            self.node.spin_once(0.02)

    # ---------------------------------------------------------------- peers
    def peer_alive(self, names: tuple[str, ...]) -> bool:
        return any(self.monitor.is_alive(n) for n in names)

    def peer_lost(self, names: tuple[str, ...]) -> bool:
        """Heard once, silent now."""
        peers = self.monitor.peers()
        return any(n in peers for n in names) and not self.peer_alive(names)

    def learner_restarts(self) -> int:
        peer = self.monitor.peers().get("learner")
        return 0 if peer is None else peer.restarts

    def _silence(self, names: tuple[str, ...], what: str) -> Callable[[int, float], str | None]:
        def on_silence(attempts: int, waited: float) -> str | None:
            if waited > self.peer_wait_s:
                return f"no answer from the {what} for {waited:.0f} s"
            lost = " (heartbeat lost)" if self.peer_lost(names) else ""
            self.note(f"waiting for the {what}{lost}")
            return None
        return on_silence

    def ask_world(self, msg: world_control_t, *, resend: bool = False,
                  allow_refused: bool = False) -> trial_event_t:
        """Send a command and wait (patiently) for the world's answer."""
        reply = self.control.request_patiently(msg, resend=resend,
                                               on_silence=self._silence(WORLD_NODE_NAMES,
                                                                        "world"))
        self.note(None)
        if reply.event == trial_event_t.REFUSED and not allow_refused:
            raise LexlcmError(f"world refused command {msg.command} for {msg.object_name!r}: "
                              f"{reply.detail}")
        return reply

    def command(self, command: int, *, trial_id: int = -1, trial_index: int = 0,
                object_name: str = "", phase: str = "", max_steps: int = 0,
                allow_refused: bool = False) -> trial_event_t:
        return self.ask_world(self.control_msg(command, trial_id=trial_id,
                                               trial_index=trial_index,
                                               object_name=object_name, phase=phase,
                                               max_steps=max_steps),
                              allow_refused=allow_refused)

    @staticmethod
    def control_msg(command: int, *, trial_id: int = -1, trial_index: int = 0,
                    object_name: str = "", phase: str = "", max_steps: int = 0
                    ) -> world_control_t:
        msg = world_control_t()
        msg.command = command
        msg.max_steps = max_steps
        msg.trial_id = trial_id
        msg.trial_index = trial_index
        msg.object_name = object_name
        msg.phase = phase
        return msg

    def wait_for_peers(self, timeout_s: float = 60.0) -> None:
        """Until the learner answers with a status and the world answers a RESET."""
        self.say("waiting for the learner")
        self.wait_for(lambda: self.status is not None, timeout_s, "the learner's first status")
        self.say("waiting for the world")
        # a RESET sent before the world listens waits out a request timeout: its first
        # heartbeat says it does (waited for as long as that timeout, no longer)
        self.wait_for(lambda: self.peer_alive(WORLD_NODE_NAMES), self.request_timeout_s,
                      "the world's heartbeat", required=False)
        self.command(world_control_t.RESET)

    def wait_for_world(self) -> None:
        """Until the world (or driver) beats again, at most ``lcm.peer_wait_s``."""
        if not self.peer_alive(WORLD_NODE_NAMES):
            self.note("waiting for the world (heartbeat lost)")
            self.wait_for(lambda: self.peer_alive(WORLD_NODE_NAMES), self.peer_wait_s,
                          "the world to come back")
            self.note(None)

    # ---------------------------------------------------------------- phases
    def hint(self, kind: str, index: int, name: str) -> world_control_t:
        """The PREPARE_TRIAL (``kind`` "trial", ``index`` its id) or PREPARE_PRESENT
        (``kind`` "present", ``index`` the label's count from 0) that names what follows."""
        if kind == "trial":
            return self.control_msg(world_control_t.PREPARE_TRIAL, trial_id=index,
                                    trial_index=index, object_name=name)
        return self.control_msg(world_control_t.PREPARE_PRESENT,
                                trial_index=PRESENT_INDEX_BASE + index, object_name=name)

    def trial(self, trial_id: int, name: str, phase: int, phase_trial: int,
              prepare: world_control_t | None = None) -> dict[str, Any]:
        """One interaction trial: START_TRIAL, then wait for the learner to finish it.

        If the trial is interrupted (the learner gives it up, or restarts), it is
        started again from its beginning with a new command. ``prepare`` (a
        :meth:`hint` of what follows) goes to the world once it has ended this trial,
        so that it sets the next one up while the learner ends this one.
        """
        # From the event log, not the learner's status: a learner that finished the
        # trial before this caregiver started (it restarted) already counts its module.
        n_before = self.modules_recorded
        control = self.control_msg(world_control_t.START_TRIAL, trial_id=trial_id,
                                   trial_index=trial_id, object_name=name, phase=str(phase),
                                   max_steps=self.config.data["learner"]["max_steps_per_trial"])
        for starts in range(MAX_TRIAL_STARTS):
            self.steps.pop(trial_id, None)
            self.trial_ends.pop(trial_id, None)
            start = self.ask_world(control)
            if self._await_trial(trial_id, control, start, prepare):
                break
            self.counters["trials_started_again"] += 1
            log.warning("trial %d interrupted; starting it again (%d)", trial_id, starts + 1)
        else:
            raise TransportError(f"caregiver: trial {trial_id} was interrupted "
                                 f"{MAX_TRIAL_STARTS} times")
        steps, kicks, reason, rewards = self._close_trial(trial_id)
        s = self.status
        event = {"event": "trial", "phase": phase, "trial": trial_id, "phase_trial": phase_trial,
                 "object": name, "module": s["selected_module"],
                 "created": s["n_modules"] > n_before, "n_modules": s["n_modules"],
                 "reliability": s["reliability"], "action_value_error": s["action_value_error"],
                 "rewards": rewards, "steps": steps, "kicks": kicks,
                 "reason": _REASONS.get(reason, str(reason))}
        self.record(event)
        self.modules_recorded = int(s["n_modules"])
        return event

    def _await_trial(self, trial_id: int, control: world_control_t, start: trial_event_t,
                     prepare: world_control_t | None = None) -> bool:
        """Wait for the learner to finish the trial ``start`` began; False: start it again.

        ``prepare`` is sent once the world's END of the trial has come."""
        control_seq = int(start.control_seq)
        restarts = self.learner_restarts()
        last_send = self.node.clock()
        deadline = last_send + self.cg["trial_timeout_s"]
        replay_every = max(2 * self.request_timeout_s, 0.5)
        while True:
            if self.node.stop_requested:
                raise LexlcmError(f"stopped while waiting for trial {trial_id}")
            if prepare is not None and trial_id in self.trial_ends:
                self.control.tell(prepare)  # a hint: the world does not answer it
                prepare = None
            s = self.status
            if s is not None and s["last_trial_id"] >= trial_id:
                self.note(None)
                return True
            if self.learner_restarts() != restarts:
                # A new learner, from its last checkpoint: it may have finished the
                # trial before dying; if not, the trial is run again.
                self.note("the learner restarted")
                self.status = None
                self.wait_for(lambda: self.status is not None, self.peer_wait_s,
                              "the restarted learner's status")
                self.note(None)
                return self.status["last_trial_id"] >= trial_id
            state = faults.parse_learner_state(s["state"]) if s else faults.LearnerState("other")
            if state.kind == "abandoned" and state.control_seq == control_seq:
                self.wait_for_world()
                return False
            running = (state.kind == "trial" and state.control_seq == control_seq
                       and not state.note.startswith("waiting for frame"))
            now = self.node.clock()
            if not running and now - last_send >= replay_every \
                    and self.status_received_at > last_send:
                # The learner has not begun it: the START or its first frame was lost.
                # The same command again: the world answers it from memory.
                self.counters["commands_repeated"] += 1
                self.ask_world(control, resend=True)
                last_send = self.node.clock()
            if self.peer_lost(("learner",)):
                self.note("waiting for the learner (heartbeat lost)")
            elif state.kind == "trial" and "waiting for the world" in state.note:
                self.note("waiting for the world (heartbeat lost)")
            else:
                self.note(None)
            if now > deadline:
                raise TransportError(f"caregiver: timed out after {self.cg['trial_timeout_s']:g}"
                                     f" s waiting for the learner to finish trial {trial_id}")
            self.node.spin_once(0.02)

    def _close_trial(self, trial_id: int) -> tuple[int, int, int, list[float]]:
        """The world's side of a finished trial: ``(steps, kicks, reason, rewards)``.

        A trial that ended by itself is described by its last step result; one
        that the learner ended (its own step limit) is ended in the world.
        """
        steps = self.steps.pop(trial_id, {})
        rewards = [float(steps[k].reward) for k in sorted(steps)]
        last = steps[max(steps)] if steps else None
        if last is not None and last.trial_done and len(steps) == max(steps):
            self.trial_ends.pop(trial_id, None)
            return int(last.steps_in_trial), int(last.kicks_in_trial), int(last.done_reason), \
                rewards
        end = self.trial_ends.pop(trial_id, None)
        if end is None:
            end = self.command(world_control_t.END_TRIAL, trial_id=trial_id, allow_refused=True)
        if end.event == trial_event_t.END and end.trial_id == trial_id:
            return int(end.steps), int(end.kicks), int(end.reason), rewards
        # The world no longer knows the trial (it restarted after the learner finished).
        if last is None:
            return 0, 0, trial_event_t.REASON_ABORTED, rewards
        return int(last.steps_in_trial), int(last.kicks_in_trial), \
            int(last.done_reason) if last.trial_done else trial_event_t.REASON_ABORTED, rewards

    def teach(self, k: int, name: str, prepare: world_control_t | None = None
              ) -> dict[str, Any]:
        """Present an object and give its word about the frame the world reports
        (``prepare``, a :meth:`hint` of what follows, goes to the world meanwhile)."""
        control = self.control_msg(world_control_t.PRESENT, trial_index=PRESENT_INDEX_BASE + k,
                                   object_name=name, phase="labels")
        shown = self.ask_world(control)
        if prepare is not None:
            self.control.tell(prepare)  # a hint: the world does not answer it
        self.label_seq += 1
        seq = self.label_seq
        given_before = self.status["labels_given"] if self.status else None
        label = label_t()
        label.seq = seq
        label.word = self.words[name]
        label.frame_seq = int(shown.first_frame_seq)
        label.trial_id = -1
        t0 = self.node.clock()
        while True:
            self.node.publish(LABEL, label)
            try:
                self.wait_for(lambda: self.status is not None
                              and self.status["last_label_seq"] == seq,
                              self.request_timeout_s, f"the learner to take label {seq}")
                break
            except TransportError:
                if self.node.clock() - t0 > self.peer_wait_s:
                    raise TransportError(
                        f"caregiver: the learner never confirmed label {seq} ({label.word!r}) "
                        f"on {self.node.full_channel(LABEL)!r}") from None
            # The label or its frame was lost (or the learner is restarting): show the
            # object again with the same command (the world re-sends the frame from
            # memory; a restarted world shows the same view anew), then say it again.
            self.counters["labels_repeated"] += 1
            self.note("waiting for the learner" + (" (heartbeat lost)"
                                                   if self.peer_lost(("learner",)) else ""))
            shown = self.ask_world(control, resend=True)
            if int(shown.first_frame_seq) != label.frame_seq:
                label.frame_seq = int(shown.first_frame_seq)
                label.utime = 0
        self.note(None)
        s = self.status
        event = {"event": "label", "count": k + 1, "object": name, "word": label.word,
                 "labels": s["labels"], "hebbian": s["hebbian"], "n_modules": s["n_modules"]}
        problem = self.label_problem(label, given_before, s)
        if problem:
            log.error("%s", problem)
            event["error"] = problem
        self.record(event)
        return event

    @staticmethod
    def label_problem(label: label_t, given_before: int | None,
                      status: dict[str, Any]) -> str | None:
        """Whether the learner's status shows the label learnt as given (None: it does).

        The learner must hold the word and have learnt exactly one label since the
        status before it was given; anything else means another publisher taught
        it too (a forged LABEL, docs/security.md) or the frame showed no object.
        """
        if label.word not in status["labels"]:
            return (f"label {label.seq} {shown(label.word)} was not learnt (the learner's "
                    f"words: {shown(status['labels'])})")
        if given_before is not None and status["labels_given"] != given_before + 1:
            return (f"label {label.seq} {shown(label.word)}: the learner counts "
                    f"{status['labels_given'] - given_before} labels learnt for it, not 1 "
                    "(another publisher on LABEL?)")
        return None

    def teaching_problem(self, labels_taught: int) -> str | None:
        """Whether the learner learnt more (or other) labels than were given (None: no).

        Checked once the run is over, from the last LEARNER_STATUS: a forged LABEL
        learnt between two of this caregiver's escapes :meth:`label_problem`.
        """
        s = self.status
        if s is None:
            return None
        strange = [w for w in s["labels"] if w not in set(self.words.values())]
        if strange:
            return (f"the learner learnt words no object has: {shown(strange)} "
                    "(another publisher on LABEL?)")
        if s["labels_given"] != labels_taught:
            return (f"the learner counts {s['labels_given']} labels learnt, "
                    f"{labels_taught} were given")
        return None

    def learner_errors(self) -> list[str]:
        """Errors the learner counts in its last heartbeat (checkpoints not written)."""
        peer = self.monitor.peers().get("learner")
        if peer is None:
            return []
        counters = dict(zip(peer.heartbeat.counter_names, peer.heartbeat.counter_values))
        failed = int(counters.get("learner:checkpoint_errors", 0))
        return [f"the learner could not write {failed} checkpoint(s) (learner.log)"] \
            if failed else []

    def evaluate(self, images: dict[str, np.ndarray], phase3_trials: int) -> dict[str, Any]:
        """Ask the learner to name every test image; score against the true words."""
        correct: Counter[str] = Counter()
        total: Counter[str] = Counter()
        paths: Counter[str] = Counter()
        names = images["names"]
        replies = self.ask_names_seen(list(images["digests"]))
        for i in range(len(names)):
            name = str(names[i])
            reply = replies.get(i) or self.ask_name(images["images"][i], images["digests"][i])
            total[name] += 1
            paths[reply["path"]] += 1
            if reply["word"] == str(images["labels"][i]):
                correct[name] += 1
        per_object = {name: correct[name] / total[name] for name in self.exp["new_objects"]
                      if total[name]}
        event = {"event": "evaluation", "trial": phase3_trials,
                 "mean": float(np.mean(list(per_object.values()))) if per_object else 0.0,
                 "per_object": per_object, "paths": dict(paths)}
        self.record(event)
        return event

    def ask_names_seen(self, digests: list[str]) -> dict[int, dict[str, Any]]:
        """The learner's answers for the images among ``digests`` it has answered about
        before, by index, in LABEL_BATCH_QUERY round trips (by digest alone). An image
        the learner no longer holds (it restarted) is left out and forgotten here, so
        that :meth:`ask_name` sends its pixels again."""
        seen = [i for i, d in enumerate(digests) if d in self.images_seen_by_learner]
        on_silence = self._silence(("learner",), "learner")
        replies: dict[int, dict[str, Any]] = {}
        for start in range(0, len(seen), conv.MAX_BATCH_IMAGES):
            chunk = seen[start:start + conv.MAX_BATCH_IMAGES]
            msg = self.batch_queries.request_patiently(
                conv.batch_query_to_msg([digests[i] for i in chunk], 0), on_silence=on_silence)
            answers = conv.batch_answer_from_msg(msg)
            if len(answers) != len(chunk):  # malformed: these images are asked one by one
                self.counters["bad_batch_answers"] += 1
                log.warning("%s: query %d has %d answers for %d images; asking them one by "
                            "one", self.node.full_channel(LABEL_BATCH_ANSWER), msg.query_id,
                            len(answers), len(chunk))
                continue
            for i, answer in zip(chunk, answers):
                if answer["image_unknown"]:
                    self.images_seen_by_learner.discard(digests[i])
                else:
                    replies[i] = answer
        return replies

    def ask_name(self, rgb: np.ndarray, digest: str) -> dict[str, Any]:
        """The learner's answer for one test image (a LABEL_QUERY round trip).

        An image the learner has answered about before is named by its digest
        alone; if the learner no longer holds it (it restarted), the pixels go again.
        """
        on_silence = self._silence(("learner",), "learner")
        if digest in self.images_seen_by_learner:
            reply = conv.answer_from_msg(self.queries.request_patiently(
                conv.query_to_msg(None, 0, digest=digest), on_silence=on_silence))
            if not reply["image_unknown"]:
                return reply
            self.images_seen_by_learner.discard(digest)
        reply = conv.answer_from_msg(self.queries.request_patiently(
            conv.query_to_msg(rgb, 0, digest=digest), on_silence=on_silence))
        self.images_seen_by_learner.add(digest)
        return reply

    def run(self) -> dict[str, Any]:
        """The whole experiment; returns the summary (also written to summary.json)."""
        t0 = time.monotonic()
        self.out.mkdir(parents=True, exist_ok=True)
        done = read_events(self.events_path) if self.events_path.exists() else []
        exp = self.exp
        images = self.test_images() if exp["phase3_trials"] >= 0 and exp["new_objects"] else None
        self.images = images
        self.wait_for_peers()
        done = self.reconcile(done)
        schedule1 = phase1_schedule(exp["training_objects"], exp["phase1_blocks"],
                                    exp["phase1_trials"],
                                    self.rng if exp["phase1_shuffle_rounds"] else None)
        schedule2 = phase2_schedule(exp["training_objects"], exp["phase2_repetitions"], self.rng)
        schedule3 = phase3_schedule(exp["new_objects"], exp["phase3_trials"], exp["phase3_order"],
                                    self.rng)
        finished_trials = {e["trial"] for e in done if e["event"] == "trial"}
        self.modules_recorded = next((int(e["n_modules"]) for e in reversed(done)
                                      if e["event"] == "trial"), 0)
        finished_labels = {e["count"] for e in done if e["event"] == "label"}
        finished_evals = {e["trial"] for e in done if e["event"] == "evaluation"}
        self.label_seq = len(finished_labels)
        n1 = len(schedule1)
        # what follows each trial and presentation, named to the world as it ends
        plan = [*(("trial", i, name) for i, name in enumerate(schedule1)),
                *(("present", k, name) for k, name in enumerate(schedule2)),
                *(("trial", n1 + t, name) for t, name in enumerate(schedule3))]
        hints = {item[:2]: self.hint(*following) for item, following in zip(plan, plan[1:])}
        for i, name in enumerate(schedule1):
            self.progress = i
            if i in finished_trials:
                continue
            self.say(f"phase 1 trial {i + 1}/{n1} {name} modules "
                     f"{self.status['n_modules'] if self.status else 0}")
            self.trial(i, name, 1, i, prepare=hints.get(("trial", i)))
        for k, name in enumerate(schedule2):
            self.progress = n1 + k
            if k + 1 in finished_labels:
                continue
            self.say(f"phase 2 label {k + 1}/{len(schedule2)} {self.words[name]!r}")
            self.teach(k, name, prepare=hints.get(("present", k)))
        success = None
        for t in range(len(schedule3) + 1):
            self.progress = n1 + len(schedule2) + t
            if images is not None and t % exp["evaluate_every"] == 0 and t not in finished_evals:
                self.say(f"phase 3 evaluating after {t} trials")
                success = self.evaluate(images.result(), t)["mean"]
            if t == len(schedule3):
                break
            if n1 + t not in finished_trials:
                self.say(f"phase 3 trial {t + 1}/{len(schedule3)} {schedule3[t]} success "
                         f"{'-' if success is None else f'{success:.2f}'}")
                self.trial(n1 + t, schedule3[t], 3, t, prepare=hints.get(("trial", n1 + t)))
        self.progress = n1 + len(schedule2) + len(schedule3)
        summary = summarize(read_events(self.events_path), seed=self.config.data["seed"],
                            training_objects=exp["training_objects"], labels=self.words,
                            first_block={n: exp["phase1_blocks"][0] if exp["phase1_blocks"] else 0
                                         for n in exp["training_objects"]})
        events = read_events(self.events_path)
        errors = [e.get("error") for e in events if e.get("error")]
        teaching = self.teaching_problem(sum(e["event"] == "label" for e in events))
        errors += [teaching] if teaching else []
        errors += self.learner_errors()
        if errors:
            summary["errors"] = errors
        summary["caregiver_seconds"] = round(time.monotonic() - t0, 3)
        (self.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        self.say("done")
        return summary

    def reconcile(self, done: list[dict[str, Any]]) -> list[dict[str, Any]]:
        """The recorded events the learner's state contains; ``events.jsonl`` cut to them.

        A learner resumed from an older checkpoint (``previous.json``, after the
        last one was refused) has not learned the last trials or labels recorded;
        they are dropped (the file is rewritten atomically, the old one kept as
        ``events.jsonl.before-resume``) and done again, identically.
        """
        s = self.status
        keep: list[dict[str, Any]] = []
        for e in done:
            if (e.get("event") == "trial" and e["trial"] > s["last_trial_id"]) or \
                    (e.get("event") == "label" and e["count"] > s["last_label_seq"]):
                break
            keep.append(e)
        if len(keep) < len(done):
            log.warning("the learner's checkpoint ends before event %d of %d in %s; the rest "
                        "is done again", len(keep) + 1, len(done), self.events_path)
            backup = self.events_path.with_name(self.events_path.name + ".before-resume")
            backup.write_bytes(self.events_path.read_bytes())
            tmp = self.events_path.with_name(f".{self.events_path.name}.tmp")
            tmp.write_text("".join(json.dumps(e) + "\n" for e in keep))
            os.replace(tmp, self.events_path)
        return keep

    def test_images(self) -> Future:
        """The test images (``images``, ``names``, ``labels``) and each one's ``digests``,
        being read by a thread of their own: phase 3 is the first to need them.

        The file is checked at once (it exists and has every array); reading its pixels
        and their digests takes half a second that the start of the run need not wait.
        """
        from bullet_world.testimages import check_test_images, load_test_images

        path = self.exp["test_images_file"]
        if not path:
            path = self.out / "test_images.npz"
            if not path.exists():
                from lexlcm.experiment.testimages import generate_for_config

                generate_for_config(self.config.data, path)
        check_test_images(path)

        def read() -> dict[str, Any]:
            images = load_test_images(path)
            images["digests"] = [conv.image_digest(np.ascontiguousarray(img))
                                 for img in images["images"]]
            return images

        reader = ThreadPoolExecutor(max_workers=1, thread_name_prefix="test-images")
        images = reader.submit(read)
        reader.shutdown(wait=False)
        return images

    # ---------------------------------------------------------------- interactive
    def run_interactive(self) -> None:
        """A human conductor on the terminal (the real robot)."""
        # the frame a label names: the newest one (the scripted run labels PRESENTED ones)
        self.node.subscribe(CAMERA, camera_frame_t, self._on_frame, queue="latest")
        self.wait_for_peers()
        trial_id = 0 if self.status is None else self.status["last_trial_id"] + 1
        print("lexlcm caregiver: commands: 't NAME' run a trial with object NAME in view; "
              "'l WORD' teach WORD about the current view; 'q' quit", flush=True)
        while not self.node.stop_requested:
            line = self.ask("caregiver> ").strip()
            if line in ("q", "quit", "exit"):
                break
            verb, _, arg = line.partition(" ")
            if verb == "t" and arg:
                event = self.trial(trial_id, arg, 1, trial_id)
                print(f"trial {trial_id}: module {event['module']} of {event['n_modules']}, "
                      f"rewards {event['rewards']}", flush=True)
                trial_id += 1
            elif verb == "l" and arg:
                self.node.spin_once(0.1)
                self.label_seq += 1
                label = label_t()
                label.seq, label.word, label.frame_seq, label.trial_id = \
                    self.label_seq, arg, self.last_frame_seq, -1
                self.node.publish(LABEL, label)
                seq = self.label_seq
                self.wait_for(lambda: self.status is not None
                              and self.status["last_label_seq"] == seq, 10.0, "the learner")
                print(f"taught {arg!r}; labels {self.status['labels']}", flush=True)
            else:
                print("?  t NAME | l WORD | q", flush=True)


_REASONS = {trial_event_t.REASON_NONE: "none", trial_event_t.REASON_KICKS_DONE: "kicks_done",
            trial_event_t.REASON_OBJECT_LOST: "object_lost",
            trial_event_t.REASON_STEP_LIMIT: "step_limit",
            trial_event_t.REASON_ABORTED: "aborted"}


def main(args) -> int:
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s caregiver %(levelname)s %(message)s")
    config = load_from_args(args)
    out = Path(args.out) if args.out else Path("results") / "caregiver"
    caregiver = Caregiver(config, out)
    caregiver.node.install_signal_handlers()
    log.info("caregiver up (pid %d) on %s prefix %r", os.getpid(), caregiver.node.url,
             caregiver.node.prefix)
    try:
        if args.interactive or config.data["caregiver"]["mode"] == "interactive":
            caregiver.run_interactive()
        else:
            caregiver.run()
    finally:
        caregiver.node.close()
    return 0
