"""``lexlcm world``: the PyBullet world on the LCM channel contract (PROTOCOL.md).

A thin shell around :class:`bullet_world.world.World`, lockstep: nothing moves
unless a command or an action asks (no action, no time passes), as fast as the
CPU allows.

* WORLD_CONTROL -> TRIAL_EVENT (echoing ``control_seq``): START_TRIAL places the
  object (its pose a function of the seed and ``trial_index`` alone), publishes
  the first CAMERA frame and answers START naming it; PRESENT does the same for a
  label presentation (PRESENTED); END_TRIAL, RESET and SHUTDOWN as the protocol says.
* ACTION -> CAMERA frame after the action, then STEP_RESULT (echoing ``seq``); the
  last step of a trial is followed by TRIAL_EVENT END.

Both repliers are idempotent: a repeated seq (a retry after a lost reply) is
answered from memory and never acted on twice, so a lossy bus changes no result.
The learner gets pixels, the reward and "lost" only; ground truth stays here.

Reliability (issue 7, docs/reliability.md): the world waits out a learner that
stops answering. A trial stays where it is; the heartbeat state says
``in_trial T: waiting for the learner (heartbeat lost)``; a START_TRIAL for the
running trial (the caregiver starting it again for a restarted learner) starts
it afresh from its seeded start, so the trial run again is the same trial.
"""

from __future__ import annotations

import logging
import os
import sys
from typing import Any

from lexlcm.bus import conversions as conv
from lexlcm.bus import faults
from lexlcm.bus.node import (
    ACTION,
    CAMERA,
    STEP_RESULT,
    TRIAL_EVENT,
    WORLD_CONTROL,
    HeartbeatMonitor,
    Node,
    Replier,
)
from lexlcm.config.loader import Config, load_from_args
from lexlcm.errors import ConfigError
from lexlcm.msgs import action_t, step_result_t, trial_event_t, world_control_t

log = logging.getLogger("lexlcm.world")

#: World reasons (bullet_world.world) -> protocol reasons (trial_event_t).
REASONS = {None: trial_event_t.REASON_NONE, "kicks": trial_event_t.REASON_KICKS_DONE,
           "off_carpet": trial_event_t.REASON_OBJECT_LOST,
           "out_of_view": trial_event_t.REASON_OBJECT_LOST,
           "step_limit": trial_event_t.REASON_STEP_LIMIT,
           "aborted": trial_event_t.REASON_ABORTED}


class WorldNode:
    """The world process.

    Args:
        config: the resolved config (sections ``world``, ``lcm``, ``seed``).
        node: an existing node (tests over memq); default opens one from the config.
    """

    def __init__(self, config: Config, node: Node | None = None):
        from bullet_world.object_set import load_objects
        from bullet_world.world import World

        world_cfg = dict(config.data["world"])
        objects_file = world_cfg.get("objects")
        objects = load_objects(objects_file)
        self.world = World(world_cfg, objects, seed=int(config.data["seed"]),
                           config_source=config.origin("world"))
        lcm_cfg = config.data["lcm"]
        self.dropper = faults.publish_wrapper_from_config(lcm_cfg, "world")
        self.node = node or Node("world", url=lcm_cfg["url"], prefix=lcm_cfg["prefix"],
                                 heartbeat_period_s=lcm_cfg["heartbeat_period_s"],
                                 publish_wrapper=self.dropper)
        faults.install_dropper(self.node, self.dropper)
        self.frame_seq = 0
        self.event_seq = 0
        self.trial_id = -1
        self.trial_object = ""
        self.trial_phase = ""
        self.trial_index = -1
        self.first_frame_seq = -1
        self.trial_kicks = 0
        self.trial_steps = 0
        self.last_end: trial_event_t | None = None
        self.trials_restarted = 0
        self.actions = Replier(self.node, ACTION, action_t, STEP_RESULT, self._on_action)
        self.control = Replier(self.node, WORLD_CONTROL, world_control_t, TRIAL_EVENT,
                               self._on_control, reply_seq_field="control_seq")
        self.monitor = HeartbeatMonitor(self.node, timeout_s=lcm_cfg["peer_timeout_s"])
        self.node.add_counter_source(lambda: {"world:trials_restarted": self.trials_restarted})
        self.node.state = "idle"

    # ---------------------------------------------------------------- messages
    def _frame(self, rgb, trial_id: int):
        msg = conv.image_to_msg(rgb, frame_seq=self.frame_seq,
                                camera_utime=int(self.world.sim_time_s * 1e6), trial_id=trial_id)
        self.frame_seq += 1
        return msg

    def _event(self, event: int, *, reason: int = trial_event_t.REASON_NONE, kicks: int = 0,
               steps: int = 0, first: int = -1, last: int = -1, detail: str = "",
               control_seq: int = -1) -> trial_event_t:
        msg = trial_event_t()
        msg.seq = self.event_seq
        self.event_seq += 1
        msg.control_seq = control_seq
        msg.event = event
        msg.trial_id = self.trial_id
        msg.trial_index = self.trial_index
        msg.object_name = self.trial_object
        msg.phase = self.trial_phase
        msg.reason = reason
        msg.kicks, msg.steps = kicks, steps
        msg.first_frame_seq, msg.last_frame_seq = first, last
        msg.detail = detail
        return msg

    def _refuse(self, detail: str) -> trial_event_t:
        log.warning("refused: %s", detail)
        return self._event(trial_event_t.REFUSED, detail=detail)

    def _on_control(self, msg: world_control_t) -> Any:
        c = msg.command
        if c in (world_control_t.PREPARE_TRIAL, world_control_t.PREPARE_PRESENT):
            # A hint, never answered; what START_TRIAL or PRESENT would refuse is refused then.
            if not self.world.trial_active and msg.object_name in self.world.objects \
                    and msg.trial_index >= 0:
                prepare = self.world.prepare_trial if c == world_control_t.PREPARE_TRIAL \
                    else self.world.prepare_present
                prepare(msg.object_name, int(msg.trial_index))
            return None
        if c in (world_control_t.START_TRIAL, world_control_t.PRESENT):
            if msg.object_name not in self.world.objects:
                return self._refuse(f"unknown object {msg.object_name!r} (objects: "
                                    f"{', '.join(self.world.objects.names)})")
            if msg.trial_index < 0:
                return self._refuse(f"negative trial_index {msg.trial_index}")
            self.trial_object, self.trial_phase = msg.object_name, msg.phase
            self.trial_index = int(msg.trial_index)
            if c == world_control_t.START_TRIAL:
                if self.world.trial_active:
                    # The caregiver starts a trial again (its learner restarted or gave
                    # the trial up); the seeded start makes it the same trial.
                    self.trials_restarted += 1
                    log.warning("trial %d (step %d) given up for trial %d from its start",
                                self.trial_id, self.trial_steps, msg.trial_id)
                self.trial_id = int(msg.trial_id)
                self.trial_kicks = self.trial_steps = 0
                obs = self.world.start_trial(msg.object_name, int(msg.trial_index),
                                             max_kicks=msg.max_kicks or None,
                                             max_steps=msg.max_steps or None)
                self.node.state = f"in_trial {self.trial_id}"
                event = trial_event_t.START
            else:
                self.trial_id = -1
                obs = self.world.present(msg.object_name, int(msg.trial_index))
                self.node.state = "presenting"
                event = trial_event_t.PRESENTED
            frame = self._frame(obs.rgb, self.trial_id)
            self.first_frame_seq = frame.frame_seq
            return [(CAMERA, frame), (TRIAL_EVENT, self._event(event, first=frame.frame_seq,
                                                               last=frame.frame_seq))]
        if c == world_control_t.END_TRIAL:
            if self.last_end is not None and self.last_end.trial_id == msg.trial_id:
                return self._event(trial_event_t.END, reason=self.last_end.reason,
                                   kicks=self.last_end.kicks, steps=self.last_end.steps,
                                   first=self.last_end.first_frame_seq,
                                   last=self.last_end.last_frame_seq)
            if msg.trial_id != self.trial_id or not self.world.trial_active:
                return self._refuse(f"no running trial {msg.trial_id}")
            self.world.present(self.trial_object, self.trial_index)  # stops the trial
            self.node.state = "idle"
            return self._end(trial_event_t.REASON_ABORTED, self.trial_kicks, self.trial_steps)
        if c == world_control_t.RESET:
            # PROTOCOL.md: forget the active trial and the answers to actions.
            if self.world.trial_active:
                self.world.present(self.trial_object, self.trial_index)
                log.info("RESET: trial %d forgotten at step %d", self.trial_id,
                         self.trial_steps)
            self.trial_id = -1
            self.actions.clear()
            self.node.state = "idle"
            return self._event(trial_event_t.RESET_DONE)
        if c == world_control_t.SHUTDOWN:
            self.node.stop()
            return self._event(trial_event_t.SHUTTING_DOWN)
        return self._refuse(f"unknown command {c}")

    def _end(self, reason: int, kicks: int, steps: int) -> trial_event_t:
        end = self._event(trial_event_t.END, reason=reason, kicks=kicks, steps=steps,
                          first=self.first_frame_seq, last=self.frame_seq - 1)
        self.last_end = end
        return end

    def _on_action(self, msg: action_t) -> Any:
        result = step_result_t()
        result.trial_id = msg.trial_id
        result.action = msg.action
        result.frame_seq = -1
        if msg.trial_id != self.trial_id:
            result.status = step_result_t.STATUS_WRONG_TRIAL
            return result
        if not self.world.trial_active:
            result.status = step_result_t.STATUS_NO_TRIAL
            return result
        if not 0 <= msg.action < action_t.N_ACTIONS:
            result.status = step_result_t.STATUS_BAD_ACTION
            return result
        # PROTOCOL.md: no frame follows an action that lost the object
        out = self.world.step(int(msg.action), frame_when_lost=False)
        frame = None if out.rgb is None else self._frame(out.rgb, self.trial_id)
        result.status = step_result_t.STATUS_OK
        result.reward = float(out.reward)
        result.displacement_m = float(out.displacement_m)
        result.object_lost = bool(out.object_lost)
        result.kicks_in_trial = int(out.kicks)
        result.steps_in_trial = int(out.steps)
        result.trial_done = bool(out.trial_done)
        result.done_reason = REASONS[out.reason]
        result.frame_seq = -1 if frame is None else frame.frame_seq
        self.trial_kicks, self.trial_steps = int(out.kicks), int(out.steps)
        replies = [(STEP_RESULT, result)] if frame is None \
            else [(CAMERA, frame), (STEP_RESULT, result)]
        if out.trial_done:
            self.node.state = "idle"
            replies.append((TRIAL_EVENT, self._end(REASONS[out.reason], out.kicks, out.steps)))
        return replies

    def spin(self) -> None:
        while not self.node.stop_requested:
            self.node.spin_once(0.05)
            self._update_state()

    def _update_state(self) -> None:
        """Say in the heartbeat when a trial is waiting for a learner that went silent."""
        if not self.world.trial_active:
            return
        lost = "learner" in self.monitor.peers() and not self.monitor.is_alive("learner")
        state = f"in_trial {self.trial_id}"
        if lost:
            state += ": waiting for the learner (heartbeat lost)"
        if state != self.node.state:
            log.info("state: %s", state)
            self.node.state = state

    def close(self) -> None:
        self.world.close()
        self.node.close()


def main(args) -> int:
    logging.basicConfig(level=logging.INFO, stream=sys.stderr,
                        format="%(asctime)s world %(levelname)s %(message)s")
    config = load_from_args(args)
    try:
        node = WorldNode(config)
    except KeyError as e:
        raise ConfigError(f"unknown object {e}", source=config.origin("world"),
                          key_path="world.objects") from e
    node.node.install_signal_handlers()
    log.info("world up (pid %d, seed %d) on %s prefix %r", os.getpid(), config.data["seed"],
             node.node.url, node.node.prefix)
    try:
        node.spin()
    finally:
        node.close()
    return 0
