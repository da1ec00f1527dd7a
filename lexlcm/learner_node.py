"""``lexlcm learner``: the thin LCM shell around :class:`lexlcm.core.learner.Learner`.

Subscribes, converts (:mod:`lexlcm.conversions`), calls the core, publishes:

* TRIAL_EVENT START -> ``begin_trial`` on the frame ``first_frame_seq`` names, then the
  lockstep loop: ACTION (request, retried with the same seq) -> STEP_RESULT and the
  after-action CAMERA frame -> ``observe_step``; when the step result says the trial
  is done, ``end_trial``, a checkpoint, and a LEARNER_STATUS naming the trial.
* LABEL -> ``teach_label`` on the frame the label names; LEARNER_STATUS with
  ``last_label_seq``. A label seq already learned is not learned again.
* LABEL_QUERY -> ``answer`` -> LABEL_ANSWER (idempotent by query id).

The world and the hardware driver look the same from here (PROTOCOL.md): frames are
kept in a ring by ``frame_seq`` and looked up by the seq a message names.

Checkpoints (``OUT/checkpoint``) are written after every trial and every label;
``--resume OUT`` continues from the last one, so a learner killed and started
again decides exactly as one never interrupted (issue 7).
"""

from __future__ import annotations

import collections
import copy
import json
import logging
import os
import sys
from pathlib import Path
from typing import Any

from lexlcm import conversions as conv
from lexlcm.config import Config, load_from_args
from lexlcm.core.learner import Learner
from lexlcm.errors import CheckpointError, MessageError, TransportError
from lexlcm.msgs import (action_t, camera_frame_t, label_query_t, label_t, step_result_t,
                         trial_event_t)
from lexlcm.node import (ACTION, CAMERA, LABEL, LABEL_ANSWER, LABEL_QUERY, LEARNER_STATUS,
                         STEP_RESULT, TRIAL_EVENT, HeartbeatMonitor, Node, NodeStopped, Replier,
                         Requester)

log = logging.getLogger("lexlcm.learner")

FRAME_RING = 256
FRAME_WAIT_S = 2.0


class LearnerNode:
    """The learner process.

    Args:
        config: the resolved config.
        out: directory for the checkpoint and the learner's trial log (None: none).
        resume: directory with a checkpoint to continue from.
        node: an existing node (tests over memq); default opens one from the config.
    """

    def __init__(self, config: Config, out: Path | None = None, resume: Path | None = None,
                 node: Node | None = None):
        self.config = config
        lcm_cfg = config.data["lcm"]
        self.node = node or Node("learner", url=lcm_cfg["url"], prefix=lcm_cfg["prefix"],
                                 heartbeat_period_s=lcm_cfg["heartbeat_period_s"])
        self.out = out
        self.checkpointing = bool(config.data["learner"]["checkpoint"]) and out is not None
        if resume is not None:
            self.learner = Learner.load(Path(resume) / "checkpoint")
            meta = self.learner.meta
            log.info("resumed from %s: %d trials, %d labels", resume,
                     self.learner.trials_done, self.learner.labels_given)
        else:
            self.learner = Learner(config.data["learner"], config.data["seed"])
            meta = self.learner.meta
        meta.setdefault("last_trial_id", -1)
        meta.setdefault("last_label_seq", -1)
        self.frames: collections.OrderedDict[int, camera_frame_t] = collections.OrderedDict()
        self.pending_trial: trial_event_t | None = None
        self.pending_labels: collections.deque[label_t] = collections.deque()
        self.status_seq = 0
        self.counters = collections.Counter()
        n = self.node
        n.subscribe(CAMERA, camera_frame_t, self._on_frame, queue="deep")
        n.subscribe(TRIAL_EVENT, trial_event_t, self._on_trial_event, queue="deep")
        n.subscribe(LABEL, label_t, self._on_label, queue="deep")
        self.replier = Replier(n, LABEL_QUERY, label_query_t, LABEL_ANSWER, self._on_query,
                               seq_field="query_id", reply_seq_field="query_id", cache_size=16)
        self.actions = Requester(n, ACTION, STEP_RESULT, step_result_t,
                                 timeout_s=lcm_cfg["request_timeout_s"],
                                 retries=lcm_cfg["request_retries"])
        self.monitor = HeartbeatMonitor(n, timeout_s=lcm_cfg["peer_timeout_s"])
        n.add_counter_source(lambda: {f"learner:{k}": v for k, v in self.counters.items()})
        n.state = "idle"

    # ---------------------------------------------------------------- handlers
    def _on_frame(self, channel: str, msg: camera_frame_t) -> None:
        self.frames[int(msg.frame_seq)] = msg
        self.frames.move_to_end(int(msg.frame_seq))
        while len(self.frames) > FRAME_RING:
            self.frames.popitem(last=False)

    def _on_trial_event(self, channel: str, msg: trial_event_t) -> None:
        if msg.event == trial_event_t.START:
            if msg.trial_id <= self.learner.meta["last_trial_id"]:
                # A trial this learner has finished (a repeated command, or a caregiver
                # that restarted): say so again instead of running it twice.
                self.publish_status()
                return
            self.pending_trial = msg

    def _on_label(self, channel: str, msg: label_t) -> None:
        self.pending_labels.append(msg)

    def _on_query(self, msg: label_query_t):
        try:
            query_id, rgb = conv.query_from_msg(msg, channel=self.node.full_channel(LABEL_QUERY))
        except MessageError as e:
            self.counters["bad_queries"] += 1
            log.warning("%s", e)
            return None
        self.counters["queries"] += 1
        return conv.answer_to_msg(self.learner.answer(rgb), query_id)

    # ---------------------------------------------------------------- helpers
    def frame(self, frame_seq: int, timeout_s: float = FRAME_WAIT_S):
        """The RGB image of frame ``frame_seq``, waiting for it briefly; None if it never came."""
        deadline = self.node.clock() + timeout_s
        while int(frame_seq) not in self.frames:
            if self.node.clock() > deadline or self.node.stop_requested:
                self.counters["frames_missing"] += 1
                return None
            self.node.spin_once(0.01)
        try:
            return conv.image_from_msg(self.frames[int(frame_seq)],
                                       channel=self.node.full_channel(CAMERA))
        except MessageError as e:
            self.counters["bad_frames"] += 1
            log.warning("%s", e)
            return None

    def publish_status(self, phase: str = "") -> None:
        msg = conv.status_to_msg(self.learner.status(), seq=self.status_seq,
                                 last_label_seq=self.learner.meta["last_label_seq"],
                                 last_trial_id=self.learner.meta["last_trial_id"],
                                 phase=phase, state=self.node.state)
        self.status_seq += 1
        self.node.publish(LEARNER_STATUS, msg)

    def checkpoint(self) -> None:
        if self.checkpointing:
            self.learner.save(self.out / "checkpoint")

    def log_event(self, record: dict[str, Any]) -> None:
        if self.out is None:
            return
        with open(self.out / "trials.jsonl", "a") as f:
            f.write(json.dumps(record) + "\n")

    # ---------------------------------------------------------------- work
    def run_trial(self, start: trial_event_t) -> None:
        rgb = self.frame(start.first_frame_seq)
        if rgb is None:
            log.warning("trial %d: first frame %d never arrived; trial skipped",
                        start.trial_id, start.first_frame_seq)
            return
        # to undo a trial the world could not finish (deep: components share arrays)
        snapshot = copy.deepcopy(self.learner.state_dict())
        self.node.state = "in_trial"
        self.learner.begin_trial(rgb)
        done = False
        try:
            while not done:
                action = self.learner.choose_action()
                request = action_t()
                request.trial_id = int(start.trial_id)
                request.action = int(action)
                reply = self.actions.request(request)
                if reply.status != step_result_t.STATUS_OK:
                    raise TransportError(f"world refused action for trial {start.trial_id} "
                                         f"(status {reply.status})")
                after = self.frame(reply.frame_seq) if not reply.object_lost else None
                self.learner.observe_step(action, reply.reward, after, bool(reply.object_lost))
                done = bool(reply.trial_done) or (
                    self.learner.steps_in_trial >= self.learner.max_steps_per_trial)
        except (TransportError, NodeStopped) as e:
            # The world stopped answering (or refused): forget the partial trial so that
            # when the caregiver runs it again, it is decided as if for the first time.
            self.learner.load_state_dict(snapshot)
            self.counters["trials_abandoned"] += 1
            self.node.state = "idle"
            log.warning("trial %d abandoned: %s", start.trial_id, e)
            if isinstance(e, NodeStopped):
                raise
            return
        summary = self.learner.end_trial()
        self.learner.meta["last_trial_id"] = int(start.trial_id)
        self.checkpoint()
        self.node.state = "idle"
        self.log_event({"trial_id": int(start.trial_id), "object": start.object_name,
                        "phase": start.phase, **summary.__dict__})
        self.publish_status(start.phase)

    def teach(self, msg: label_t) -> None:
        if msg.seq <= self.learner.meta["last_label_seq"]:
            self.publish_status()
            return
        rgb = self.frame(msg.frame_seq)
        if rgb is None:
            log.warning("label %d %r: frame %d never arrived; not learned", msg.seq, msg.word,
                        msg.frame_seq)
            return
        if not self.learner.teach_label(msg.word, rgb):
            self.counters["labels_without_object"] += 1
        self.learner.meta["last_label_seq"] = int(msg.seq)
        self.checkpoint()
        self.publish_status("labels")

    def spin(self) -> None:
        """Serve until stopped (SIGINT, SIGTERM)."""
        self.publish_status()
        last_status = self.node.clock()
        while not self.node.stop_requested:
            self.node.spin_once(0.05)
            while self.pending_labels and not self.node.stop_requested:
                self.teach(self.pending_labels.popleft())
            if self.pending_trial is not None:
                start, self.pending_trial = self.pending_trial, None
                try:
                    self.run_trial(start)
                except NodeStopped:
                    break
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
    if resume is not None and not (resume / "checkpoint" / "state.json").exists():
        raise CheckpointError(f"{resume}: no checkpoint to resume from "
                              f"({resume / 'checkpoint' / 'state.json'} missing)")
    node = LearnerNode(config, out, resume)
    node.node.install_signal_handlers()
    log.info("learner up (pid %d) on %s prefix %r", os.getpid(), node.node.url,
             node.node.prefix)
    try:
        node.spin()
    finally:
        node.close()
    return 0
