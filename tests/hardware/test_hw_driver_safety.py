"""The driver process and the firmware's safety rules: RESET and ESTOP during a kick, a latched e-stop.

The firmware emulator runs in this test process (its pty is the driver's
``--kicker``), so the test sees what the emulated robot did and when; the
driver is a real ``lexlcm driver`` process over udpm:// on the test port.
"""

from __future__ import annotations

import time

import pytest
from test_hw_driver_process import learner_node, recording, start_driver  # noqa: F401

from hardware_driver.emulator import KickerEmulator
from lexlcm.bus.node import (
    ACTION,
    HEARTBEAT,
    STEP_RESULT,
    TRIAL_EVENT,
    WORLD_CONTROL,
    HeartbeatMonitor,
    Requester,
)
from lexlcm.msgs import action_t, heartbeat_t, step_result_t, trial_event_t, world_control_t

pytestmark = [pytest.mark.udpm, pytest.mark.slow, pytest.mark.timeout(180)]


@pytest.fixture
def long_kicks():
    """An emulated robot whose motions take 5 s."""
    with KickerEmulator(motion_s=5.0) as emu:
        yield emu


@pytest.fixture
def driver(udpm_test_url, unique_prefix, recording, long_kicks):  # noqa: F811
    procs = []

    def start():
        proc = start_driver(udpm_test_url, unique_prefix, f"images:{recording}/*.png",
                            "--kicker", long_kicks.port)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=20)


class Peer:
    """The learner's side: control and action requesters, the heartbeats and results seen."""

    def __init__(self, url: str, prefix: str):
        self.node, self.frames = learner_node(url, prefix)
        self.monitor = HeartbeatMonitor(self.node, timeout_s=2.0)
        self.control = Requester(self.node, WORLD_CONTROL, TRIAL_EVENT, trial_event_t,
                                 reply_seq_field="control_seq", timeout_s=5.0, retries=2)
        self.results: list[step_result_t] = []
        self.beats: list[heartbeat_t] = []
        self.node.subscribe(STEP_RESULT, step_result_t, lambda ch, m: self.results.append(m))
        self.node.subscribe(HEARTBEAT, heartbeat_t, lambda ch, m: self.beats.append(m))

    def command(self, kind: int, **fields) -> trial_event_t:
        msg = world_control_t()
        msg.command, msg.trial_id, msg.trial_index = kind, -1, -1
        for name, value in fields.items():
            setattr(msg, name, value)
        return self.control.request(msg)

    def start(self, trial_id: int) -> trial_event_t:
        return self.command(world_control_t.START_TRIAL, trial_id=trial_id, trial_index=0,
                            object_name="ball", phase="behavior")

    def send_kick(self, trial_id: int, seq: int) -> None:
        """Publish an ACTION KICK without waiting for its result."""
        msg = action_t()
        msg.seq, msg.trial_id, msg.action = seq, trial_id, action_t.KICK
        self.node.publish(ACTION, msg)

    def wait(self, until, timeout_s: float = 10.0) -> bool:
        return self.node.spin(until=until, timeout_s=timeout_s)


def kick_running(emu: KickerEmulator) -> bool:
    return emu.firmware.moving and any(e.verb == "K" for e in emu.firmware.executed)


def test_reset_during_a_kick_stops_it(udpm_test_url, unique_prefix, long_kicks, driver):
    proc = driver()
    peer = Peer(udpm_test_url, unique_prefix)
    try:
        assert peer.monitor.wait_alive("hardware_driver", 60.0), proc.poll()
        assert peer.start(31).event == trial_event_t.START
        peer.send_kick(31, seq=1)
        assert peer.wait(lambda: kick_running(long_kicks)), "the kick never started"
        sent_at = time.monotonic()
        assert peer.command(world_control_t.RESET).event == trial_event_t.RESET_DONE
        stop = long_kicks.firmware.stops[-1]
        assert stop.reason == "STOPPED"
        # one frame period (1/30 s) to see the RESET, then the S exchange; the kick was to last 5 s
        assert stop.at - sent_at < 1.0
        assert not long_kicks.firmware.moving
        peer.wait(lambda: False, timeout_s=0.3)
        assert all(r.status != step_result_t.STATUS_OK for r in peer.results)
        assert peer.command(world_control_t.SHUTDOWN).event == trial_event_t.SHUTTING_DOWN
        assert proc.wait(timeout=20) == 0
    finally:
        peer.node.close()


def test_an_estop_during_a_kick_latches_across_a_driver_restart(udpm_test_url, unique_prefix,
                                                                long_kicks, driver):
    proc = driver()
    peer = Peer(udpm_test_url, unique_prefix)
    try:
        assert peer.monitor.wait_alive("hardware_driver", 60.0), proc.poll()
        assert peer.start(41).event == trial_event_t.START
        peer.send_kick(41, seq=1)
        assert peer.wait(lambda: kick_running(long_kicks)), "the kick never started"
        assert peer.command(world_control_t.ESTOP).event == trial_event_t.RESET_DONE
        assert peer.wait(lambda: any(r.seq == 1 for r in peer.results))
        result = next(r for r in peer.results if r.seq == 1)
        assert (result.status, result.trial_done, result.done_reason) == \
            (step_result_t.STATUS_ESTOP, True, trial_event_t.REASON_ESTOP)
        assert long_kicks.firmware.estop and long_kicks.firmware.stops[-1].reason == "ESTOP"

        proc.kill()                                   # the host dies; the latch stays
        proc.wait(timeout=20)
        peer.beats.clear()
        proc = driver()
        assert peer.wait(lambda: any(b.node == "hardware_driver" and b.state == "estop"
                                     for b in peer.beats), timeout_s=60.0), proc.poll()
        refused = peer.start(42)
        assert refused.event == trial_event_t.REFUSED and "CLEAR_ESTOP" in refused.detail
        assert [e.verb for e in long_kicks.firmware.executed].count("K") == 1

        assert peer.command(world_control_t.CLEAR_ESTOP).event == trial_event_t.RESET_DONE
        assert not long_kicks.firmware.estop
        assert peer.start(43).event == trial_event_t.START
        assert peer.command(world_control_t.SHUTDOWN).event == trial_event_t.SHUTTING_DOWN
        assert proc.wait(timeout=20) == 0
    finally:
        peer.node.close()
