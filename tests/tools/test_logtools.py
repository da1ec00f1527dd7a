"""``lexlcm record`` / ``lexlcm replay`` and the log API, against LCM's own lcm-logger and lcm-logplayer."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import lcm
import pytest
from toolhelpers import (
    VENV_BIN,
    Listener,
    Publisher,
    child_env,
    read_log,
    run_lexlcm,
    udpm_url,
    write_log,
)

from lexlcm import msgs
from lexlcm.bus.node import Node
from lexlcm.errors import ConfigError
from lexlcm.tools.logtools import iter_log, record, replay_into
from lexlcm.tools.traffic import sample_message

T0 = 1_700_000_000_000_000
LCM_LOGGER = os.path.join(lcm.LCM_BIN_DIR, "lcm-logger")


def _by_channel(events) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    for _, channel, data in events:
        out.setdefault(channel, []).append(data)
    return out


class LcmLogger:
    """LCM's ``lcm-logger`` on ``url``, known to be subscribed once a probe reached its log.

    The wheel's lcm-logger handles one message per wake-up of its GLib main loop
    and keeps LCM's default queue of 30: after a burst, messages wait in that
    queue until later traffic wakes it, and are lost if it stops first
    (measured: 40 back-to-back messages -> 1 logged; with 100 probes after
    them -> 30). So it is woken by probes after the traffic until a probe
    published after the traffic is in the log: LCM's queue is FIFO, so
    everything before it has been logged too.
    """

    PROBE = "TEST_PROBE"

    def __init__(self, url: str, path):
        self.path = path
        # The wheel's binary itself, not its console-script wrapper: the wrapper runs it
        # with subprocess.call and does not pass a SIGINT on (it SIGKILLs the logger a
        # quarter of a second later, or, where SIGINT is ignored, never stops it), so
        # the logger would never get its clean stop.
        self.proc = subprocess.Popen([LCM_LOGGER, "-f", "-q", "-l", url, str(path)],
                                     env=child_env(),
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.lc = lcm.LCM(url)
        deadline = time.monotonic() + 20
        # lcm-logger flushes every 100 ms: a non-empty file means it is subscribed
        while not (path.exists() and path.stat().st_size > 0):
            assert time.monotonic() < deadline, "lcm-logger never logged the probe"
            self.lc.publish(self.PROBE, b"before")
            time.sleep(0.05)

    def stop(self) -> list[tuple[int, str, bytes]]:
        for _ in range(200):  # 1 s of wake-ups, far more than its queue of 30 can hold
            self.lc.publish(self.PROBE, b"after")
            time.sleep(0.005)
        time.sleep(0.3)
        self.proc.send_signal(signal.SIGINT)
        self.proc.communicate(timeout=20)
        events = read_log(self.path)
        assert (events[-1][1], events[-1][2]) == (self.PROBE, b"after"), \
            "lcm-logger did not drain its queue"
        return [e for e in events if e[1] != self.PROBE]

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


def test_record_then_lcm_logplayer_then_lcm_logger_gives_the_same_messages(tmp_path, children):
    bus_a, bus_b = udpm_url(7692), udpm_url(7693)
    ours, theirs = tmp_path / "lexlcm_record.lcmlog", tmp_path / "lcm_logger.lcmlog"
    publisher = Publisher(bus_a, duration_s=1.5)
    children.append(publisher)
    recorder = Listener("record", str(ours), "--url", bus_a, ready_text="recording")
    children.append(recorder)
    publisher.go()
    sent = publisher.result()
    time.sleep(0.3)
    recorder.proc.send_signal(signal.SIGINT)  # clean stop: the log is flushed and closed
    _, err = recorder.finish()
    recorded = read_log(ours)
    assert f"wrote {len(recorded)} events" in err
    assert {ch: len(v) for ch, v in _by_channel(recorded).items()} == sent["sent"]

    logger = LcmLogger(bus_b, theirs)
    children.append(logger)
    player = subprocess.run([str(VENV_BIN / "lcm-logplayer"), "-l", bus_b, str(ours)],
                            capture_output=True, text=True, timeout=60, env=child_env())
    assert player.returncode == 0, player.stderr
    relogged = logger.stop()
    assert _by_channel(relogged) == _by_channel(recorded)  # same channels, same payloads, in order


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_record_stops_cleanly_on_signal(tmp_path, children, signum):
    url = udpm_url(7694)
    path = tmp_path / "rec.lcmlog"
    publisher = Publisher(url, duration_s=0.5, rates="STEP_RESULT=20,HEARTBEAT=10")
    children.append(publisher)
    recorder = Listener("record", str(path), "--url", url, "--channels", "STEP_.*",
                        ready_text="recording")
    children.append(recorder)
    publisher.go()
    publisher.result()
    time.sleep(0.3)
    recorder.proc.send_signal(signum)
    recorder.finish()
    events = read_log(path)
    assert [ch for _, ch, _ in events] == ["STEP_RESULT"] * 10  # the regex left HEARTBEAT out
    seqs = [msgs.step_result_t.decode(d).seq for _, _, d in events]
    assert seqs == list(range(10))


def test_record_duration_ends_by_itself_and_refuses_to_overwrite(tmp_path):
    path = tmp_path / "quiet.lcmlog"
    proc = run_lexlcm("record", str(path), "--url", udpm_url(7695), "--duration", "0.3")
    assert proc.returncode == 0, proc.stderr
    assert read_log(path) == []
    again = run_lexlcm("record", str(path), "--url", udpm_url(7695), "--duration", "0.3")
    assert again.returncode == 2 and "exists" in again.stderr and "Traceback" not in again.stderr


def _three_channel_log(path):
    events = []
    for k in range(20):
        events.append((T0 + k * 50_000, "ACTION", sample_message(msgs.action_t, k).encode()))
        events.append((T0 + k * 50_000 + 10, "STEP_RESULT",
                       sample_message(msgs.step_result_t, k).encode()))
        events.append((T0 + k * 50_000 + 20, "HEARTBEAT",
                       sample_message(msgs.heartbeat_t, k).encode()))
    return write_log(path, events), events


def test_replay_cli_with_filter_onto_the_bus_as_seen_by_lcm_logger(tmp_path, children):
    url = udpm_url(7696)
    log, events = _three_channel_log(tmp_path / "in.lcmlog")
    logger = LcmLogger(url, tmp_path / "out.lcmlog")
    children.append(logger)
    proc = run_lexlcm("replay", str(log), "--url", url, "--speed", "1",
                      "--channels", "ACTION|STEP_RESULT")
    assert proc.returncode == 0, proc.stderr
    assert "published 40 events" in proc.stderr and "20 filtered out" in proc.stderr
    relogged = logger.stop()
    assert [(ch, d) for _, ch, d in relogged] == [(ch, d) for _, ch, d in events
                                                 if ch != "HEARTBEAT"]


def test_replay_cli_as_fast_as_possible_loses_nothing(tmp_path):
    url = udpm_url(7697)
    log, events = _three_channel_log(tmp_path / "in.lcmlog")
    receiver = lcm.LCM(url)
    got = []
    sub = receiver.subscribe(".*", lambda ch, data: got.append((ch, data)))
    sub.set_queue_capacity(10_000)
    proc = run_lexlcm("replay", str(log), "--url", url, "--speed", "0")
    assert proc.returncode == 0, proc.stderr
    deadline = time.monotonic() + 10
    while len(got) < len(events) and time.monotonic() < deadline:
        receiver.handle_timeout(100)
    assert got == [(ch, d) for _, ch, d in events]


# ---------------------------------------------------------------------- in-process API


@pytest.fixture
def small_log(tmp_path):
    """STEP_RESULT seq 0..4 (seq 3 truncated) 0.1 s apart, CAMERA frames between, a self-test."""
    events = [(T0, "LCM_SELF_TEST", b"lcm self test")]
    for k in range(5):
        data = sample_message(msgs.step_result_t, k).encode()
        events.append((T0 + k * 100_000, "STEP_RESULT", data[:-1] if k == 3 else data))
        events.append((T0 + k * 100_000 + 50_000, "CAMERA",
                       sample_message(msgs.camera_frame_t, k).encode()))
    return write_log(tmp_path / "small.lcmlog", events)


def test_replay_into_a_memq_node_goes_through_its_subscriptions(small_log):
    node = Node("learner_under_test", url="memq://", heartbeat_period_s=None)
    got: list[tuple[str, int]] = []
    node.subscribe("STEP_RESULT", msgs.step_result_t, lambda ch, m: got.append(("step", m.seq)))
    node.subscribe("CAMERA", msgs.camera_frame_t, lambda ch, m: got.append(("frame", m.frame_seq)))
    stats = replay_into(small_log, node)
    node.close()
    # log order, the truncated STEP_RESULT 3 refused by the node's decode check
    assert got == [("step", 0), ("frame", 0), ("step", 1), ("frame", 1), ("step", 2),
                   ("frame", 2), ("frame", 3), ("step", 4), ("frame", 4)]
    counters = node.counters["STEP_RESULT"]
    assert (counters.received, counters.delivered, counters.truncated) == (5, 4, 1)
    assert stats.events == 10 and stats.channels == {"STEP_RESULT": 5, "CAMERA": 5}


def test_replay_into_a_handler_with_channel_filter(small_log):
    got = []
    stats = replay_into(small_log, lambda ch, data: got.append(ch), channels="CAM.*")
    assert got == ["CAMERA"] * 5 and stats.events == 5


def test_replay_into_refuses_a_node_on_the_network(small_log):
    class NetworkNode:
        url = "udpm://239.255.76.67:7667?ttl=0"
        lc = None

        def spin_once(self, timeout_s):
            raise AssertionError("must not be reached")

    with pytest.raises(ValueError, match="memq"):
        replay_into(small_log, NetworkNode())


def test_replay_into_paced_at_twice_the_speed(small_log):
    fake = {"now": 100.0}
    slept = []

    def sleep(s):
        slept.append(s)
        fake["now"] += s

    arrivals = []
    replay_into(small_log, lambda ch, data: arrivals.append(round(fake["now"] - 100.0, 9)),
                speed=2.0, clock=lambda: fake["now"], sleep=sleep)
    # log offsets 0, .05, .1, .15, ... .45 s (self-test excluded) at speed 2: half of them
    assert arrivals == [round(k * 0.025, 9) for k in range(10)]
    assert max(slept) <= 0.05  # chunked so that a stop request is noticed


def test_iter_log_skips_self_test_and_filters(small_log):
    assert [e.channel for e in iter_log(small_log)].count("LCM_SELF_TEST") == 0
    assert {e.channel for e in iter_log(small_log, "STEP_RESULT")} == {"STEP_RESULT"}
    with pytest.raises(ConfigError, match="regular expression"):
        list(iter_log(small_log, "("))


def test_record_api_writes_what_a_node_published_on_memq(tmp_path):
    lc = lcm.LCM("memq://")
    publisher = Node("publisher", lc=lc, heartbeat_period_s=None)
    sent = [sample_message(msgs.label_t, k) for k in range(3)]

    def publish(_recorder):
        for m in sent:
            publisher.publish("LABEL", m)
        publisher.publish("ACTION", sample_message(msgs.action_t, 0))

    path = tmp_path / "api.lcmlog"
    # stop at once: record() still writes what is already queued
    stats = record(path, lc=lc, channels="LAB.*", on_ready=publish, stop=lambda: True)
    events = read_log(path)
    assert [(ch, d) for _, ch, d in events] == [("LABEL", m.encode()) for m in sent]
    assert stats.events == 3
    with pytest.raises(ConfigError, match="exists"):
        record(path, lc=lc, stop=lambda: True)
