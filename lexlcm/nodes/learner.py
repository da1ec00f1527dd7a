"""``lexlcm learner``: the thin LCM shell around :class:`lexlcm.core.learner.Learner`.

Subscribes, converts (:mod:`lexlcm.bus.conversions`), calls the core, publishes:

* TRIAL_EVENT START -> ``begin_trial`` on the frame ``first_frame_seq`` names, then the
  lockstep loop: ACTION (request, re-sent with the same seq until answered) ->
  STEP_RESULT and the after-action CAMERA frame -> ``observe_step``; when the step
  result says the trial is done, ``end_trial``, a checkpoint, and a LEARNER_STATUS
  naming the trial.
* LABEL -> ``teach_label`` on the frame the label names; LEARNER_STATUS with
  ``last_label_seq`` (the label just learnt, or the repeat just refused). A label is
  learnt once per seq among the last :data:`LABEL_SEQ_WINDOW` learnt (in the
  checkpoint), in whatever order seqs come: a forged label of seq 2^63-1 is learnt
  as one (wrong) word and shuts nothing (docs/security.md).
* LABEL_QUERY -> ``answer`` -> LABEL_ANSWER (idempotent by query id); LABEL_BATCH_QUERY
  (images sent before, by digest) -> one answer each -> LABEL_BATCH_ANSWER.

The world and the hardware driver look the same from here (PROTOCOL.md): frames are
kept in a ring by ``frame_seq`` and looked up by the seq a message names.

Reliability (issue 7, docs/reliability.md):

* Checkpoints (``OUT/checkpoint``) are written after every trial and every label;
  ``--resume OUT`` continues from the last one, so a learner killed and started
  again decides exactly as one never interrupted.
* A world that stops answering is waited out: the same ACTION is re-sent, and the
  state says ``waiting for the world (heartbeat lost)`` while its heartbeat is
  missing. A world that comes back as the same process answers and the trial goes
  on; a world that restarted (or answers for another trial, or a different step)
  makes the learner undo the partial trial and report ``abandoned trial T start C``,
  and the caregiver starts the trial again (its start is a function of the seed
  and the trial's index, so it is the same trial).
* A frame that was lost is asked for again: the same ACTION seq is re-sent and the
  world re-sends the frame and the step result from memory without acting again.
  A trial or label whose frame is missing waits (state says which frame) until the
  caregiver repeats the command that produced it.
"""

from __future__ import annotations

import collections
import copy
import errno
import json
import logging
import os
import sys
from pathlib import Path
from typing import Any

from lexlcm.bus import conversions as conv
from lexlcm.bus import faults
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
    HeartbeatMonitor,
    Node,
    NodeStopped,
    Replier,
)
from lexlcm.config.loader import Config, load_from_args
from lexlcm.core.features import Percept
from lexlcm.core.learner import CURRENT, PREVIOUS, Learner, describe_checkpoint
from lexlcm.errors import CheckpointError, MessageError, TransportError
from lexlcm.msgs import (
    action_t,
    camera_frame_t,
    label_batch_query_t,
    label_query_t,
    label_t,
    step_result_t,
    trial_event_t,
)

log = logging.getLogger("lexlcm.learner")

FRAME_RING = 256
#: Names the world process beats under (the PyBullet world, the hardware driver).
WORLD_NODE_NAMES = ("world", "hardware_driver")
#: Worlds whose step replies include the after-action frame, so that asking again with the
#: same ACTION seq brings a lost frame back (the hardware driver streams its frames: a
#: lost one is gone, and the step becomes an uncertain observation after a few asks).
REPLAYS_FRAMES = ("world",)
#: How many abandoned trial starts are remembered (so that a repeated START is not run).
ABANDONED_MEMORY = 64
#: How many queried images' percepts are kept by digest (the evaluation's 400 test images
#: are asked about at every evaluation: they are perceived once). Least recently used go.
PERCEPT_MEMORY = 2048
#: How many learnt label seqs are remembered (a LABEL whose seq is among them is a repeat).
LABEL_SEQ_WINDOW = 1024
STATUS_NAMES = {step_result_t.STATUS_NO_TRIAL: "no trial running",
                step_result_t.STATUS_WRONG_TRIAL: "another trial is running",
                step_result_t.STATUS_BAD_ACTION: "bad action"}


class _Abandon(Exception):
    """The trial cannot go on with this world; undo it and say why."""


def resolve_checkpoint(path: str | Path) -> tuple[Path, str]:
    """``(checkpoint directory, file name)`` for what ``--resume`` names.

    ``path`` may be the learner's output directory (its ``checkpoint/state.json``),
    a checkpoint directory (its ``state.json``), or a checkpoint file itself
    (``.../checkpoint/previous.json`` to continue from the one before the last).

    Raises:
        CheckpointError: there is no checkpoint there.
    """
    path = Path(path)
    if path.is_file():
        return path.parent, path.name
    for directory in (path / "checkpoint", path):
        if (directory / CURRENT).exists():
            return directory, CURRENT
        if (directory / PREVIOUS).exists():
            # never start afresh (the caregiver would drop every recorded trial)
            raise CheckpointError(f"{directory / CURRENT} missing but {PREVIOUS} is there: "
                                  f"to continue from it, rename it to {CURRENT}")
    raise CheckpointError(f"{path}: no checkpoint to resume from "
                          f"({path / 'checkpoint' / CURRENT} missing)")


class LearnerNode:
    """The learner process.

    Args:
        config: the resolved config.
        out: directory for the checkpoint and the learner's trial log (None: none).
        resume: a checkpoint to continue from (see :func:`resolve_checkpoint`).
        node: an existing node (tests over memq); default opens one from the config.
    """

    def __init__(self, config: Config, out: Path | None = None, resume: Path | None = None,
                 node: Node | None = None):
        self.config = config
        lcm_cfg = config.data["lcm"]
        self.dropper = faults.publish_wrapper_from_config(lcm_cfg, "learner")
        self.node = node or Node("learner", url=lcm_cfg["url"], prefix=lcm_cfg["prefix"],
                                 heartbeat_period_s=lcm_cfg["heartbeat_period_s"],
                                 publish_wrapper=self.dropper)
        faults.install_dropper(self.node, self.dropper)
        self.out = out
        self.request_timeout_s = float(lcm_cfg["request_timeout_s"])
        self.request_retries = int(lcm_cfg["request_retries"])
        self.peer_wait_s = float(lcm_cfg["peer_wait_s"])
        self.checkpointing = bool(config.data["learner"]["checkpoint"]) and out is not None
        if resume is not None:
            directory, name = resolve_checkpoint(resume)
            self.learner = Learner.load(directory, name=name)
            log.info("resumed from %s: %d trials, %d labels", directory / name,
                     self.learner.trials_done, self.learner.labels_given)
        else:
            self.learner = Learner(config.data["learner"], config.data["seed"])
        meta = self.learner.meta
        meta.setdefault("last_trial_id", -1)
        meta.setdefault("last_label_seq", -1)
        meta.setdefault("label_seqs", [] if meta["last_label_seq"] < 0
                        else [meta["last_label_seq"]])
        self.frames: collections.OrderedDict[int, camera_frame_t] = collections.OrderedDict()
        self.pending_start: trial_event_t | None = None
        self.pending_start_since = 0.0
        self.labels: collections.deque[label_t] = collections.deque()
        self.label_since: float | None = None
        self.running_start: int | None = None  # control_seq of the trial being run
        self.abandoned: collections.OrderedDict[int, int] = collections.OrderedDict()
        self.status_seq = 0
        self.counters: collections.Counter[str] = collections.Counter()
        self.percepts: collections.OrderedDict[str, Percept] = collections.OrderedDict()
        n = self.node
        n.subscribe(CAMERA, camera_frame_t, self._on_frame, queue="deep")
        n.subscribe(TRIAL_EVENT, trial_event_t, self._on_trial_event, queue="deep")
        n.subscribe(LABEL, label_t, self._on_label, queue="deep")
        self.replier = Replier(n, LABEL_QUERY, label_query_t, LABEL_ANSWER, self._on_query,
                               seq_field="query_id", reply_seq_field="query_id", cache_size=16)
        self.batch_replier = Replier(n, LABEL_BATCH_QUERY, label_batch_query_t,
                                     LABEL_BATCH_ANSWER, self._on_batch_query,
                                     seq_field="query_id", reply_seq_field="query_id",
                                     cache_size=4)
        self.actions = faults.PatientRequester(n, ACTION, STEP_RESULT, step_result_t,
                                               timeout_s=self.request_timeout_s,
                                               retries=self.request_retries)
        # a caregiver that starts (or restarts) gets the status at once, not within 1 s
        self.monitor = HeartbeatMonitor(n, timeout_s=lcm_cfg["peer_timeout_s"],
                                        on_peer=lambda name: self.publish_status())
        n.add_counter_source(lambda: {f"learner:{k}": v for k, v in self.counters.items()})
        n.state = faults.STATE_IDLE

    # ---------------------------------------------------------------- handlers
    def _on_frame(self, channel: str, msg: camera_frame_t) -> None:
        self.frames[int(msg.frame_seq)] = msg
        self.frames.move_to_end(int(msg.frame_seq))
        while len(self.frames) > FRAME_RING:
            self.frames.popitem(last=False)

    def _on_trial_event(self, channel: str, msg: trial_event_t) -> None:
        if msg.event != trial_event_t.START:
            return
        if msg.trial_id <= self.learner.meta["last_trial_id"]:
            # A trial this learner has finished (a repeated command, or a caregiver
            # that restarted): say so again instead of running it twice.
            self.publish_status()
            return
        if msg.control_seq in self.abandoned or msg.control_seq == self.running_start:
            # A repeat of a start being run, or of one given up: the caregiver
            # starts an abandoned trial again with a new command.
            self.publish_status()
            return
        if self.pending_start is None or self.pending_start.control_seq != msg.control_seq:
            self.pending_start_since = self.node.clock()
        # The newest copy wins: a restarted world answers a repeated command with
        # a new first frame.
        self.pending_start = msg

    def _on_label(self, channel: str, msg: label_t) -> None:
        for i, queued in enumerate(self.labels):
            if queued.seq == msg.seq:
                self.labels[i] = msg  # a repeat, maybe about a frame shown again
                return
        self.labels.append(msg)

    def _on_query(self, msg: label_query_t):
        try:
            query_id, digest, rgb = conv.query_from_msg(
                msg, channel=self.node.full_channel(LABEL_QUERY))
        except MessageError as e:
            self.counters["bad_queries"] += 1
            log.warning("%s", e)
            return None
        self.counters["queries"] += 1
        if rgb is None:
            return self._answer_by_digest(digest, query_id)
        percept = self.learner.perception.perceive(rgb)
        if digest:
            self.percepts[digest] = percept
            while len(self.percepts) > PERCEPT_MEMORY:
                self.percepts.popitem(last=False)
        return conv.answer_to_msg(self.learner.answer_percept(percept), query_id)

    def _answer_by_digest(self, digest: str, query_id: int):
        """The answer for an image sent before, from its kept percept (``image_unknown``
        when it is not held)."""
        percept = self.percepts.get(digest)
        if percept is None:
            self.counters["unknown_images"] += 1
            return conv.unknown_image_to_msg(query_id)
        self.percepts.move_to_end(digest)
        return conv.answer_to_msg(self.learner.answer_percept(percept), query_id)

    def _on_batch_query(self, msg: label_batch_query_t):
        try:
            query_id, digests = conv.batch_query_from_msg(
                msg, channel=self.node.full_channel(LABEL_BATCH_QUERY))
        except MessageError as e:
            self.counters["bad_queries"] += 1
            log.warning("%s", e)
            return None
        self.counters["queries"] += len(digests)
        return conv.batch_answer_to_msg([self._answer_by_digest(d, query_id) for d in digests],
                                        query_id)

    # ---------------------------------------------------------------- helpers
    def image(self, frame_seq: int):
        """The RGB image of frame ``frame_seq`` if it has arrived (and decodes), else None."""
        msg = self.frames.get(int(frame_seq))
        if msg is None:
            return None
        try:
            return conv.image_from_msg(msg, channel=self.node.full_channel(CAMERA))
        except MessageError as e:
            self.counters["bad_frames"] += 1
            log.warning("%s", e)
            del self.frames[int(frame_seq)]
            return None

    def wait_image(self, frame_seq: int, timeout_s: float):
        """The image of ``frame_seq``, spinning up to ``timeout_s`` for it; None if missing."""
        deadline = self.node.clock() + timeout_s
        while True:
            rgb = self.image(frame_seq)
            if rgb is not None or self.node.clock() > deadline or self.node.stop_requested:
                return rgb
            self.node.spin_once(0.01)

    def world_peer(self):
        """The world's (or driver's) :class:`~lexlcm.bus.node.PeerInfo`, None if never heard."""
        peers = self.monitor.peers()
        heard = [peers[name] for name in WORLD_NODE_NAMES if name in peers]
        return max(heard, key=lambda p: p.last_heard) if heard else None

    def world_lost(self) -> bool:
        """The world was heard once and its heartbeat has stopped."""
        peer = self.world_peer()
        return peer is not None and not any(self.monitor.is_alive(n) for n in WORLD_NODE_NAMES)

    def world_pid(self) -> int | None:
        """The pid in the world's last heartbeat (None if never heard)."""
        peer = self.world_peer()
        return None if peer is None else int(peer.heartbeat.pid)

    def set_state(self, state: str) -> None:
        """Change the state (heartbeats, status); a change is published at once."""
        if state != self.node.state:
            self.node.state = state
            log.info("state: %s", state)
            self.publish_status()

    def publish_status(self, phase: str = "", label_seq: int | None = None) -> None:
        """LEARNER_STATUS; ``label_seq``: the label it answers for (default: the last learnt)."""
        if label_seq is None:
            label_seq = self.learner.meta["last_label_seq"]
        msg = conv.status_to_msg(self.learner.status(), seq=self.status_seq,
                                 last_label_seq=label_seq,
                                 last_trial_id=self.learner.meta["last_trial_id"],
                                 phase=phase, state=self.node.state)
        self.status_seq += 1
        try:
            self.node.publish(LEARNER_STATUS, msg)
        except TransportError as e:  # the status is informational; the next one follows
            log.warning("%s", e)

    def checkpoint(self) -> None:
        if not self.checkpointing:
            return
        try:
            self.learner.save(self.out / "checkpoint")
        except OSError as e:
            self.counters["checkpoint_errors"] += 1
            if e.errno == errno.ENOSPC:
                raise self.disk_full(self.out / "checkpoint") from e
            # Keep learning (the state is still in memory); the caregiver reports the
            # count from the heartbeat, and the run exits non-zero.
            log.error("checkpoint not written: %s", e)

    def disk_full(self, where: Path) -> CheckpointError:
        """The one line a learner stops with when nothing more can be written."""
        good = describe_checkpoint(self.out / "checkpoint")
        kept = f"the last good checkpoint ({good}) is kept" if good else "no checkpoint kept"
        return CheckpointError(f"{where}: no space left on device; {kept}: free space, then "
                               "lexlcm run --resume")

    def log_event(self, record: dict[str, Any]) -> None:
        if self.out is None:
            return
        try:
            with open(self.out / "trials.jsonl", "a") as f:
                f.write(json.dumps(record) + "\n")
        except OSError as e:
            if e.errno == errno.ENOSPC:
                raise self.disk_full(self.out / "trials.jsonl") from e
            raise CheckpointError(f"{self.out / 'trials.jsonl'}: not written "
                                  f"({e.strerror})") from e

    # ---------------------------------------------------------------- work
    def _step(self, request: action_t, start: trial_event_t, world_pid: int | None):
        """One lockstep step: the step result and the after-action image (None if lost)."""
        trial, control = int(start.trial_id), int(start.control_seq)

        def on_silence(attempts: int, waited: float) -> str | None:
            pid = self.world_pid()
            if world_pid is not None and pid is not None and pid != world_pid:
                return f"the world restarted (pid {world_pid} -> {pid})"
            if waited > self.peer_wait_s:
                return f"no answer from the world for {waited:.0f} s"
            if self.world_lost():
                self.set_state(faults.trial_state(trial, control,
                                                  "waiting for the world (heartbeat lost)"))
            return None

        reply = self.actions.request_patiently(request, on_silence=on_silence)
        peer = self.world_peer()
        replays = peer is not None and peer.heartbeat.node in REPLAYS_FRAMES
        t0 = self.node.clock()
        resend = 0
        while True:
            self.set_state(faults.trial_state(trial, control))
            if reply.status != step_result_t.STATUS_OK:
                raise _Abandon(f"the world refused the action "
                               f"({STATUS_NAMES.get(reply.status, reply.status)})")
            expected = self.learner.steps_in_trial + 1
            if reply.trial_id != trial or reply.steps_in_trial != expected:
                raise _Abandon(f"the world is not in this trial's step {expected} (trial "
                               f"{reply.trial_id}, step {reply.steps_in_trial})")
            if reply.object_lost:
                return reply, None
            rgb = self.wait_image(reply.frame_seq, self.request_timeout_s)
            if rgb is not None:
                return reply, rgb
            if resend >= self.request_retries and (
                    not replays or self.node.clock() - t0 > self.peer_wait_s):
                break
            # Ask again with the same seq: the world re-sends the frame and the
            # step result from memory, without acting again.
            resend += 1
            self.counters["frames_asked_again"] += 1
            reply = self.actions.request_patiently(request, on_silence=on_silence, resend=True)
        self.counters["frames_missing"] += 1
        log.warning("trial %d: frame %d never arrived; an uncertain observation", trial,
                    reply.frame_seq)
        return reply, None

    def run_trial(self, start: trial_event_t, rgb) -> None:
        """Run one trial from its START (whose first frame ``rgb`` has arrived)."""
        trial, control = int(start.trial_id), int(start.control_seq)
        # to undo a trial the world could not finish (deep: components share arrays)
        snapshot = copy.deepcopy(self.learner.state_dict())
        world_pid = self.world_pid()
        self.running_start = control
        self.set_state(faults.trial_state(trial, control))
        self.learner.begin_trial(rgb)
        done = False
        try:
            while not done:
                action = self.learner.choose_action()
                request = action_t()
                request.trial_id = trial
                request.action = int(action)
                reply, after = self._step(request, start, world_pid)
                self.learner.observe_step(action, reply.reward, after, bool(reply.object_lost))
                done = bool(reply.trial_done) or (
                    self.learner.steps_in_trial >= self.learner.max_steps_per_trial)
        except (_Abandon, TransportError) as e:
            # Forget the partial trial so that when the caregiver runs it again, it is
            # decided as if for the first time.
            self.learner.load_state_dict(snapshot)
            self.running_start = None
            if isinstance(e, NodeStopped):
                raise
            self.abandoned[control] = trial
            while len(self.abandoned) > ABANDONED_MEMORY:
                self.abandoned.popitem(last=False)
            self.counters["trials_abandoned"] += 1
            log.warning("trial %d (start %d) abandoned: %s", trial, control, e)
            self.set_state(faults.abandoned_state(trial, control, str(e).split(";")[-1].strip()))
            return
        summary = self.learner.end_trial()
        self.learner.meta["last_trial_id"] = trial
        self.checkpoint()
        self.running_start = None
        self.node.state = faults.STATE_IDLE
        self.log_event({"trial_id": trial, "object": start.object_name,
                        "phase": start.phase, **summary.__dict__})
        self.publish_status(start.phase)

    def teach(self, msg: label_t, rgb) -> None:
        if not self.learner.teach_label(msg.word, rgb):
            self.counters["labels_without_object"] += 1
        meta = self.learner.meta
        meta["last_label_seq"] = int(msg.seq)
        meta["label_seqs"] = [*meta["label_seqs"], int(msg.seq)][-LABEL_SEQ_WINDOW:]
        self.checkpoint()
        self.node.state = faults.STATE_IDLE
        self.publish_status("labels")

    def _work_on_labels(self) -> None:
        while self.labels and not self.node.stop_requested:
            msg = self.labels[0]
            if msg.seq in self.learner.meta["label_seqs"]:
                # learnt already: say so (the caregiver may have missed the status)
                self.labels.popleft()
                self.label_since = None
                self.publish_status(label_seq=int(msg.seq))
                continue
            rgb = self.image(msg.frame_seq)
            now = self.node.clock()
            if rgb is None:
                if self.label_since is None:
                    self.label_since = now
                elif now - self.label_since > self.peer_wait_s:
                    self.labels.popleft()
                    self.label_since = None
                    self.counters["labels_frame_missing"] += 1
                    log.warning("label %d %r: frame %d never arrived; not learned", msg.seq,
                                msg.word, msg.frame_seq)
                    continue
                elif now - self.label_since > self.request_timeout_s:
                    self.set_state(faults.label_wait_state(msg.seq, msg.frame_seq))
                return  # keep serving; the caregiver shows the object again
            self.labels.popleft()
            self.label_since = None
            self.teach(msg, rgb)

    def _work_on_trial(self) -> None:
        start = self.pending_start
        if start is None:
            return
        if start.trial_id <= self.learner.meta["last_trial_id"] \
                or start.control_seq in self.abandoned:
            self.pending_start = None
            return
        rgb = self.image(start.first_frame_seq)
        waited = self.node.clock() - self.pending_start_since
        if rgb is None:
            if waited > self.peer_wait_s:
                self.pending_start = None
                self.abandoned[int(start.control_seq)] = int(start.trial_id)
                self.counters["trials_abandoned"] += 1
                self.set_state(faults.abandoned_state(
                    start.trial_id, start.control_seq,
                    f"first frame {start.first_frame_seq} never arrived"))
            elif waited > self.request_timeout_s:
                self.set_state(faults.trial_state(
                    start.trial_id, start.control_seq,
                    f"waiting for frame {start.first_frame_seq}"))
            return
        self.pending_start = None
        self.run_trial(start, rgb)

    def _idle_state(self) -> None:
        state = self.node.state
        if state == faults.STATE_IDLE and self.world_lost():
            self.set_state(faults.STATE_WORLD_LOST)
        elif state == faults.STATE_WORLD_LOST and not self.world_lost():
            self.set_state(faults.STATE_IDLE)

    def serve_once(self) -> None:
        """Do the work the messages handled so far ask for: labels, then a trial.

        ``spin`` calls it after every ``spin_once``; a test or a replay that spins a
        shared ``memq://`` LCM itself calls it the same way.
        """
        self._work_on_labels()
        self._work_on_trial()
        self._idle_state()

    def spin(self) -> None:
        """Serve until stopped (SIGINT, SIGTERM)."""
        self.publish_status()
        last_status = self.node.clock()
        while not self.node.stop_requested:
            self.node.spin_once(0.02)
            self._work_on_labels()
            try:
                self._work_on_trial()
            except NodeStopped:
                break
            self._idle_state()
            if self.node.clock() - last_status > 1.0:
                self.publish_status()
                last_status = self.node.clock()

    def close(self) -> None:
        self.node.close()


def main(args) -> int:
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s learner %(levelname)s %(message)s")
    config = load_from_args(args)
    out = Path(args.out) if args.out else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    resume = Path(args.resume) if args.resume else None
    node = LearnerNode(config, out, resume)
    node.node.install_signal_handlers()
    log.info("learner up (pid %d) on %s prefix %r", os.getpid(), node.node.url,
             node.node.prefix)
    try:
        node.spin()
    finally:
        node.close()
    return 0
