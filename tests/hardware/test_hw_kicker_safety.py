"""The kicker's safety rules and the wait for DONE: watchdog, time cap, latching e-stop, noise.

The firmware side is the emulator's :class:`Firmware` (docs/hardware.md, "Safety
rules"); the host side is :class:`KickerLink` over the emulator's pty, and in
one test a host process that is killed with SIGKILL in the middle of a move.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import pytest

from hardware_driver.emulator import Executed, Firmware, KickerEmulator
from hardware_driver.kicker import KickerLink, KickerRefused, Line, encode_line, parse_line

pytestmark = pytest.mark.timeout(60)


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def replies(data: bytes) -> list[Line]:
    return [parse_line(line + b"\n") for line in data.split(b"\n") if line]


def write_noise_later(port: str, delay_s: float, noise: bytes = b"#line noise\n") -> threading.Thread:
    """Bytes into the firmware's receive line, as if a burst of noise hit the cable."""
    def inject():
        time.sleep(delay_s)
        fd = os.open(port, os.O_WRONLY | os.O_NOCTTY)
        try:
            os.write(fd, noise)
        finally:
            os.close(fd)

    thread = threading.Thread(target=inject, daemon=True)
    thread.start()
    return thread


# ---------------------------------------------------------------------- the DONE wait

def test_line_noise_during_a_long_kick_does_not_abort_it():
    """Pins the resend path that gave up after ack_timeout_s: one 'ERR - CHECKSUM' during a
    1 s kick made the host resend, take the replayed OK, wait 0.3 s for DONE, send S and
    raise 'did not finish within 10 s'."""
    with KickerEmulator(motion_s=1.0) as emu:
        link = KickerLink(emu.port, ack_timeout_s=0.3, motion_timeout_s=10.0)
        link.open()
        try:
            noise = write_noise_later(emu.port, 0.3)
            started = time.monotonic()
            link.kick(100)
            waited = time.monotonic() - started
            noise.join()
        finally:
            link.close()
        assert [e.verb for e in emu.firmware.executed] == ["K"]   # no S: the kick ran out
        assert waited >= 0.9
        assert link.stats["bad_lines"] >= 1                      # the ERR - CHECKSUM came


def test_a_lost_done_costs_one_status_query_not_the_motion_timeout():
    with KickerEmulator(motion_s=0.2) as emu:
        link = KickerLink(emu.port, ack_timeout_s=0.3, motion_timeout_s=30.0)
        link.open()
        try:
            emu.firmware.drop_replies(1, verb="DONE")
            started = time.monotonic()
            link.kick(100)
            waited = time.monotonic() - started
        finally:
            link.close()
        assert waited < 5.0
        assert link.stats["timeouts"] == 0 and link.stats["resends"] == 0
        assert [e.verb for e in emu.firmware.executed] == ["K"]


def test_a_garbled_done_is_asked_for_at_once():
    with KickerEmulator(motion_s=0.2) as emu:
        link = KickerLink(emu.port, ack_timeout_s=0.3, motion_timeout_s=30.0)
        link.open()
        try:
            # the OK goes through; the DONE arrives with a wrong checksum
            threading.Timer(0.1, emu.firmware.corrupt_replies, args=(1,)).start()
            link.kick(100)
        finally:
            link.close()
        assert link.stats["status_queries"] >= 1
        assert link.stats["timeouts"] == 0


# ---------------------------------------------------------------------- firmware rules

def test_the_watchdog_stops_a_motion_after_2t_of_silence_and_disarms_the_kicker():
    clock = Clock()
    fw = Firmware(motion_s=5.0, watchdog_s=0.25, clock=clock)
    assert replies(fw.feed(encode_line("K", 1, 100))) == [Line("OK", 1)]
    clock.now = 0.45
    assert replies(fw.feed(encode_line("H", 2))) == [Line("OK", 2, ("MOVING", "1", "RUN"))]
    clock.now = 0.9                                   # 0.45 s after the heartbeat: alive
    assert fw.poll() == b""
    clock.now = 0.96                                  # 0.51 s > 2T
    assert replies(fw.poll()) == [Line("ERR", 1, ("WATCHDOG",))]
    assert [(s.seq, s.reason) for s in fw.stops] == [(1, "WATCHDOG")]
    assert fw.stops[0].silent_s == pytest.approx(0.51)
    assert not fw.moving and not fw.kicker_armed
    assert replies(fw.feed(encode_line("K", 3, 100))) == [Line("ERR", 3, ("DISARMED",))]
    fw.feed(encode_line("P", 4))                      # a host's handshake re-arms it
    assert replies(fw.feed(encode_line("K", 5, 100))) == [Line("OK", 5)]


def test_the_status_answer_reports_how_the_last_motion_ended():
    clock = Clock()
    fw = Firmware(motion_s=0.2, clock=clock)
    assert replies(fw.feed(encode_line("H", 1))) == [Line("OK", 1, ("IDLE", "0", "DONE"))]
    fw.feed(encode_line("R", 2, 4000, 310))
    clock.now = 0.2
    fw.poll()
    assert replies(fw.feed(encode_line("H", 3))) == [Line("OK", 3, ("IDLE", "2", "DONE"))]
    fw.fail_next("STALL")
    fw.feed(encode_line("K", 4, 100))
    clock.now = 0.4
    fw.poll()
    assert replies(fw.feed(encode_line("H", 5))) == [Line("OK", 5, ("IDLE", "4", "STALL"))]


def test_no_motion_runs_past_the_time_cap():
    clock = Clock()
    fw = Firmware(motion_s=60.0, watchdog_s=100.0, motion_cap_s=2.0, clock=clock)
    fw.feed(encode_line("M", 1, 5000, 0, 0))
    clock.now = 1.99
    assert fw.poll() == b""
    clock.now = 2.0
    assert replies(fw.poll()) == [Line("ERR", 1, ("TIMECAP",))]
    assert [(s.seq, s.reason) for s in fw.stops] == [(1, "TIMECAP")]


def test_the_e_stop_button_latches_until_x():
    clock = Clock()
    fw = Firmware(motion_s=1.0, clock=clock)
    fw.feed(encode_line("K", 1, 100))
    assert replies(fw.press_estop()) == [Line("ERR", 1, ("ESTOP",))]
    assert replies(fw.feed(encode_line("K", 2, 100))) == [Line("ERR", 2, ("ESTOP",))]
    assert replies(fw.feed(encode_line("P", 3)))[0].args[-1] == "ESTOP"   # P keeps the latch
    assert replies(fw.feed(encode_line("R", 4, 4000, 310))) == [Line("ERR", 4, ("ESTOP",))]
    assert replies(fw.feed(encode_line("X", 5))) == [Line("OK", 5), Line("DONE", 5)]
    assert replies(fw.feed(encode_line("K", 6, 100))) == [Line("OK", 6)]
    assert [e.verb for e in fw.executed] == ["K", "X", "K"]


# ---------------------------------------------------------------------- host and firmware

HOST = r"""
import sys
from hardware_driver.kicker import KickerLink
link = KickerLink(sys.argv[1], ack_timeout_s=0.3, motion_timeout_s=60.0)
link.open()
print("open", flush=True)
link.move(2.0, 0.0, 0.0)
"""


def test_a_host_killed_mid_motion_leaves_the_wheels_stopped_within_2t():
    watchdog_s = 0.25
    with KickerEmulator(motion_s=30.0, watchdog_s=watchdog_s) as emu:
        host = subprocess.Popen([sys.executable, "-c", HOST, emu.port], stdout=subprocess.PIPE,
                                text=True)
        try:
            assert host.stdout.readline().strip() == "open"
            deadline = time.monotonic() + 10.0
            while not emu.firmware.moving and time.monotonic() < deadline:
                time.sleep(0.01)
            assert emu.firmware.moving
            time.sleep(4 * watchdog_s)          # the host's heartbeats keep the move going
            assert emu.firmware.moving and emu.firmware.stops == []
            killed_at = time.monotonic()
            host.kill()                          # SIGKILL: nothing of the host runs again
            host.wait(timeout=10)
            deadline = time.monotonic() + 5.0
            while emu.firmware.moving and time.monotonic() < deadline:
                time.sleep(0.005)
        finally:
            if host.poll() is None:
                host.kill()
                host.wait()
        stop = emu.firmware.stops[-1]
        assert (stop.seq, stop.reason) == (2, "WATCHDOG")
        assert stop.at - killed_at <= 2 * watchdog_s + 0.05
        assert stop.silent_s <= 2 * watchdog_s + 0.05
        assert emu.firmware.executed == [Executed("M", 2, (2000, 0, 0))]


def test_an_e_stop_latches_and_survives_a_reconnect():
    with KickerEmulator(motion_s=0.05) as emu:
        with KickerLink(emu.port, ack_timeout_s=0.3) as link:
            link.estop()
            assert link.estopped
        with KickerLink(emu.port, ack_timeout_s=0.3) as link:   # a restarted host
            assert link.estopped
            with pytest.raises(KickerRefused) as refused:
                link.kick(100)
            assert refused.value.reason == "ESTOP"
            assert "K" not in [e.verb for e in emu.firmware.executed]
            link.clear_estop()
            assert not link.estopped
            link.kick(100)
        assert [e.verb for e in emu.firmware.executed] == ["E", "X", "K"]


def test_the_e_stop_button_during_a_kick_ends_it_with_the_estop_reason():
    with KickerEmulator(motion_s=2.0) as emu:
        with KickerLink(emu.port, ack_timeout_s=0.3) as link:
            threading.Timer(0.3, emu.press_estop).start()
            started = time.monotonic()
            with pytest.raises(KickerRefused) as refused:
                link.kick(100)
            assert refused.value.reason == "ESTOP"
            assert time.monotonic() - started < 1.5
            assert link.estopped
            assert link.status().state == "ESTOP"
