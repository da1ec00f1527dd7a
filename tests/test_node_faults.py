"""A node under bad input, bad handlers, lost messages and shutdown: it counts, logs and keeps going."""

from __future__ import annotations

import os
import time

import lcm
import numpy as np
import pytest

from lexlcm.bus.node import (
    ACTION,
    CAMERA,
    HEARTBEAT,
    LABEL,
    STEP_RESULT,
    ChannelCounters,
    HeartbeatMonitor,
    Node,
    NodeStopped,
    Replier,
    Requester,
)
from lexlcm.bus.transport import (
    DEFAULT_URL,
    SELF_TEST_CHANNEL,
    DecodeFailure,
    MessageDecodeError,
    decode_exact,
    resolve_url,
)
from lexlcm.errors import TransportError
from lexlcm.msgs import action_t, camera_frame_t, heartbeat_t, label_t, step_result_t

pytestmark = pytest.mark.timeout(60)


def step_result(seq: int = 3, reward: float = 0.5) -> step_result_t:
    msg = step_result_t()
    msg.utime = 1_700_000_000_000_000
    msg.seq = seq
    msg.trial_id = 11
    msg.action = action_t.CIRCLE_CW
    msg.reward = reward
    msg.kicks_in_trial = 2
    msg.frame_seq = 40
    return msg


def small_frame(frame_seq: int = 1, size: int = 12) -> camera_frame_t:
    frame = camera_frame_t()
    frame.utime = 1
    frame.frame_seq = frame_seq
    frame.width, frame.height, frame.stride = 2, 2, 6
    frame.encoding = "rgb8"
    frame.trial_id = -1
    frame.data = bytes(range(size))
    frame.size = size
    return frame


# ---------------------------------------------------------------------------- decode_exact

def test_truncated_frame_passes_generated_decode_but_not_decode_exact():
    """Regression: the generated decode() returns a short byte[] instead of failing (facts.md)."""
    data = small_frame().encode()
    cut = data[:-5]  # the last 5 pixel bytes are missing

    lenient = camera_frame_t.decode(cut)
    assert lenient.size == 12 and len(lenient.data) == 7  # silently short

    with pytest.raises(MessageDecodeError) as excinfo:
        decode_exact(camera_frame_t, cut)
    assert excinfo.value.failure is DecodeFailure.TRUNCATED


def _negative_size_frame() -> bytes:
    # size is the int32 right before data; a hand-made -1 would make BytesIO.read read "everything"
    frame = small_frame(size=0)
    data = bytearray(frame.encode())
    data[-4:] = (-1).to_bytes(4, "big", signed=True)
    return bytes(data) + b"\x00" * 8


DECODE_CASES = {
    "empty": (b"", DecodeFailure.DECODE_ERROR),
    "half_fingerprint": (step_result().encode()[:4], DecodeFailure.TRUNCATED),
    "bare_fingerprint": (step_result().encode()[:8], DecodeFailure.TRUNCATED),
    "cut_in_fields": (step_result().encode()[:30], DecodeFailure.TRUNCATED),
    "one_byte_short": (step_result().encode()[:-1], DecodeFailure.TRUNCATED),
    "trailing_byte": (step_result().encode() + b"\x00", DecodeFailure.DECODE_ERROR),
    "wrong_known_type": (action_t().encode(), DecodeFailure.WRONG_TYPE),
    "unknown_fingerprint": (b"\x01" * 8 + step_result().encode()[8:], DecodeFailure.DECODE_ERROR),
}


@pytest.mark.parametrize("data, failure", DECODE_CASES.values(), ids=DECODE_CASES.keys())
def test_decode_exact_classifies_bad_payloads(data, failure):
    with pytest.raises(MessageDecodeError) as excinfo:
        decode_exact(step_result_t, data)
    assert excinfo.value.failure is failure


def test_decode_exact_refuses_a_negative_array_size():
    with pytest.raises(MessageDecodeError) as excinfo:
        decode_exact(camera_frame_t, _negative_size_frame())
    assert excinfo.value.failure is DecodeFailure.DECODE_ERROR
    assert "negative length" in str(excinfo.value)


def test_decode_exact_returns_the_message_for_an_exact_payload():
    msg = decode_exact(step_result_t, step_result(seq=9, reward=1.25).encode())
    assert (msg.seq, msg.reward, msg.action, msg.frame_seq) == (9, 1.25, action_t.CIRCLE_CW, 40)


# ---------------------------------------------------------------------------- a node under bad input

@pytest.fixture(params=["memq", pytest.param("udpm", marks=pytest.mark.udpm)])
def two_ends(request, unique_prefix, udpm_test_url):
    """(node under test, raw lcm.LCM to inject payloads with, kind)."""
    if request.param == "memq":
        lc = lcm.LCM("memq://")
        node = Node("victim", lc=lc, prefix=unique_prefix, heartbeat_period_s=None)
        injector = lc
    else:
        node = Node("victim", url=udpm_test_url, prefix=unique_prefix, heartbeat_period_s=None)
        injector = lcm.LCM(udpm_test_url)
    yield node, injector, request.param
    node.close()


def spin_until(node: Node, condition, rounds: int = 200) -> None:
    for _ in range(rounds):
        if condition():
            return
        node.spin_once(0.05)


def test_bad_payloads_are_counted_exactly_and_a_valid_message_still_arrives(two_ends):
    node, injector, _ = two_ends
    channel = node.full_channel(STEP_RESULT)
    got: list[step_result_t] = []
    node.subscribe(STEP_RESULT, step_result_t, lambda ch, m: got.append(m))
    rng = np.random.default_rng(20240601)
    garbage = [rng.integers(0, 256, size=n, dtype=np.uint8).tobytes() for n in (1, 9, 64, 300, 5000)]
    real = step_result().encode()
    truncated = [real[:5], real[:8], real[:30], real[:-1]]
    wrong = [action_t().encode()]
    for payload in garbage + truncated + wrong:
        injector.publish(channel, payload)
    injector.publish(channel, step_result(seq=77).encode())  # a valid one, last

    spin_until(node, lambda: got)

    c = node.counters[STEP_RESULT]
    assert [m.seq for m in got] == [77]
    assert (c.received, c.decode_errors, c.truncated, c.wrong_type, c.delivered) == (11, 5, 4, 1, 1)
    assert c.handler_errors == 0 and c.dropped_latest == 0


def test_truncated_camera_frame_is_counted_not_delivered(two_ends):
    node, injector, _ = two_ends
    got: list[camera_frame_t] = []
    node.subscribe(CAMERA, camera_frame_t, lambda ch, m: got.append(m))
    data = small_frame(frame_seq=5).encode()
    injector.publish(node.full_channel(CAMERA), data[:-3])
    injector.publish(node.full_channel(CAMERA), data)

    spin_until(node, lambda: got)

    assert [f.frame_seq for f in got] == [5] and got[0].data == bytes(range(12))
    assert node.counters[CAMERA].truncated == 1


def test_handler_exceptions_are_counted_and_do_not_stop_the_loop(two_ends):
    node, injector, _ = two_ends
    calls: list[int] = []

    def flaky(channel, msg):
        calls.append(msg.seq)
        if msg.seq == 1:
            raise ZeroDivisionError("handler bug")

    node.subscribe(STEP_RESULT, step_result_t, flaky)
    for seq in (1, 2):
        injector.publish(node.full_channel(STEP_RESULT), step_result(seq=seq).encode())

    spin_until(node, lambda: len(calls) == 2)

    assert calls == [1, 2]
    c = node.counters[STEP_RESULT]
    assert (c.delivered, c.handler_errors) == (2, 1)


def test_spinning_from_inside_a_handler_is_refused_and_counted():
    lc = lcm.LCM("memq://")
    node = Node("n", lc=lc, heartbeat_period_s=None)
    errors: list[BaseException] = []

    def reentrant(channel, msg):
        try:
            node.spin_once(0)
        except RuntimeError as e:
            errors.append(e)
            raise

    node.subscribe(STEP_RESULT, step_result_t, reentrant)
    node.publish(STEP_RESULT, step_result())
    node.spin_once(0)

    assert len(errors) == 1 and "inside a handler" in str(errors[0])
    assert node.counters[STEP_RESULT].handler_errors == 1


@pytest.mark.udpm
def test_self_test_channel_is_neither_delivered_nor_counted(private_udpm_url):
    node = Node("listener", url=private_udpm_url, heartbeat_period_s=None)
    raw_seen: list[str] = []
    node_seen: list[str] = []
    node.lc.subscribe(".*", lambda channel, data: raw_seen.append(channel))  # plain LCM, as a witness
    node.subscribe_raw(".*", lambda channel, data: node_seen.append(channel))
    other = lcm.LCM(private_udpm_url)
    other.subscribe("ANYTHING", lambda c, d: None)  # a new receiver runs LCM's self-test
    other.publish("PING", b"x")
    try:
        spin_until(node, lambda: "PING" in node_seen and SELF_TEST_CHANNEL in raw_seen)
    finally:
        node.close()

    assert SELF_TEST_CHANNEL in raw_seen  # the witness shows the self-test was on the wire
    assert "PING" in node_seen
    assert SELF_TEST_CHANNEL not in node_seen
    assert SELF_TEST_CHANNEL not in node.counters and node.counters["PING"].received >= 1


# ---------------------------------------------------------------------------- queues

def test_latest_only_delivers_the_newest_and_counts_the_rest():
    lc = lcm.LCM("memq://")
    node = Node("n", lc=lc, heartbeat_period_s=None)
    latest: list[int] = []
    node.subscribe(LABEL, label_t, lambda ch, m: latest.append(m.seq), queue="latest")
    for seq in range(1, 6):
        label = label_t()
        label.word = "ball"  # a LABEL word is never empty (else malformed)
        label.seq = seq
        node.publish(LABEL, label)

    node.spin_once(0)
    assert latest == [5]
    assert (node.counters[LABEL].delivered, node.counters[LABEL].dropped_latest) == (1, 4)

    label = label_t()
    label.word = "ball"  # a LABEL word is never empty (else malformed)
    label.seq = 6
    node.publish(LABEL, label)
    node.spin_once(0)
    assert latest == [5, 6]
    assert node.counters[LABEL].dropped_latest == 4


@pytest.mark.udpm
def test_deep_queue_survives_a_burst_that_lcms_default_queue_drops(unique_prefix, udpm_test_url):
    """Regression: LCM's own queue holds 30 and drops new messages; deep subscriptions raise it."""
    count = 200
    node = Node("n", url=udpm_test_url, prefix=unique_prefix, heartbeat_period_s=None)
    deep: list[int] = []
    default_queue: list[bytes] = []
    node.subscribe(LABEL, label_t, lambda ch, m: deep.append(m.seq))
    node.lc.subscribe(node.full_channel(LABEL), lambda c, d: default_queue.append(d))  # capacity 30
    publisher = lcm.LCM(udpm_test_url)
    for seq in range(count):
        label = label_t()
        label.word = "ball"  # a LABEL word is never empty (else malformed)
        label.seq = seq
        publisher.publish(node.full_channel(LABEL), label.encode())
    time.sleep(0.5)  # not spinning: let LCM's receive thread queue the burst

    try:
        spin_until(node, lambda: len(deep) == count, rounds=400)
    finally:
        node.close()

    assert deep == list(range(count))
    assert len(default_queue) < count


@pytest.mark.udpm
def test_latest_only_is_bounded_by_the_lcm_queue_capacity(unique_prefix, udpm_test_url):
    """Pins a documented limit: a burst longer than the LCM queue loses its newest messages."""
    node = Node("n", url=udpm_test_url, prefix=unique_prefix, heartbeat_period_s=None)
    latest: list[int] = []
    node.subscribe(LABEL, label_t, lambda ch, m: latest.append(m.seq), queue="latest", capacity=5)
    publisher = lcm.LCM(udpm_test_url)
    for seq in range(50):
        label = label_t()
        label.word = "ball"  # a LABEL word is never empty (else malformed)
        label.seq = seq
        publisher.publish(node.full_channel(LABEL), label.encode())
    time.sleep(0.5)  # not spinning: LCM's queue fills at 5 and drops the rest

    try:
        node.spin_once(0.1)
    finally:
        node.close()

    assert latest and latest[-1] < 49  # "latest" is the newest that fit, not the newest sent
    assert node.counters[LABEL].received < 50


# ---------------------------------------------------------------------------- request / reply

def _action(seq: int, action: int = action_t.KICK) -> bytes:
    msg = action_t()
    msg.utime = 1_700_000_000_000_000 + seq
    msg.seq = seq
    msg.trial_id = 3
    msg.action = action
    return msg.encode()


class CountingWorld:
    def __init__(self):
        self.calls: list[int] = []

    def act(self, request: action_t) -> step_result_t:
        self.calls.append(request.seq)
        result = step_result_t()
        result.utime = 5
        result.reward = float(len(self.calls))
        return result


def replier_setup(cache_size: int = 64):
    lc = lcm.LCM("memq://")
    world_node = Node("world", lc=lc, heartbeat_period_s=None)
    world = CountingWorld()
    replier = Replier(world_node, ACTION, action_t, STEP_RESULT, world.act, cache_size=cache_size)
    replies: list[bytes] = []
    lc.subscribe(STEP_RESULT, lambda c, d: replies.append(d))
    return lc, world_node, world, replier, replies


def drain(lc) -> None:
    while lc.handle_timeout(0) > 0:
        pass


def test_replier_answers_a_repeated_seq_from_cache_without_acting_twice():
    lc, _, world, replier, replies = replier_setup()

    lc.publish(ACTION, _action(seq=4))
    drain(lc)
    lc.publish(ACTION, _action(seq=4))  # a retry: same seq, same bytes
    drain(lc)

    assert world.calls == [4]
    assert len(replies) == 2 and replies[0] == replies[1]
    assert decode_exact(step_result_t, replies[0]).seq == 4  # the seq is echoed
    assert replier.stats == {"requests": 2, "answered": 1, "replayed": 1, "conflicts": 0}


def test_replier_treats_a_reused_seq_with_new_content_as_a_new_request():
    lc, _, world, replier, replies = replier_setup()

    lc.publish(ACTION, _action(seq=4, action=action_t.KICK))
    lc.publish(ACTION, _action(seq=4, action=action_t.CIRCLE_CCW))  # e.g. a restarted requester
    drain(lc)

    assert world.calls == [4, 4]
    assert [decode_exact(step_result_t, r).reward for r in replies] == [1.0, 2.0]
    assert replier.stats["conflicts"] == 1


def test_replier_cache_is_bounded():
    lc, _, world, replier, _ = replier_setup(cache_size=2)

    for seq in (1, 2, 3, 1):  # seq 1 was evicted by 3
        lc.publish(ACTION, _action(seq))
    lc.publish(ACTION, _action(3))  # still cached
    drain(lc)

    assert world.calls == [1, 2, 3, 1]
    assert replier.stats["replayed"] == 1


def test_replier_does_not_cache_a_failed_handler():
    lc = lcm.LCM("memq://")
    node = Node("world", lc=lc, heartbeat_period_s=None)
    calls: list[int] = []

    def fails_once(request):
        calls.append(request.seq)
        if len(calls) == 1:
            raise RuntimeError("motor stalled")
        return step_result_t()

    Replier(node, ACTION, action_t, STEP_RESULT, fails_once)
    replies: list[bytes] = []
    lc.subscribe(STEP_RESULT, lambda c, d: replies.append(d))
    for _ in range(2):
        lc.publish(ACTION, _action(seq=8))
    drain(lc)

    assert calls == [8, 8]  # the retry is acted on: nothing was answered the first time
    assert len(replies) == 1
    assert node.counters[ACTION].handler_errors == 1


def test_requester_ignores_replies_to_other_seqs():
    lc = lcm.LCM("memq://")
    node = Node("learner", lc=lc, heartbeat_period_s=None)
    requester = Requester(node, ACTION, STEP_RESULT, step_result_t, timeout_s=0.05, retries=0,
                          start_seq=10)

    def answer_wrong_then_right(channel, data):
        request = decode_exact(action_t, data)
        lc.publish(STEP_RESULT, step_result(seq=request.seq - 5).encode())  # stale
        lc.publish(STEP_RESULT, step_result(seq=request.seq, reward=2.0).encode())

    lc.subscribe(ACTION, answer_wrong_then_right)
    reply = requester.request(action_t())

    assert (reply.seq, reply.reward) == (10, 2.0)
    assert requester.stats["stale_replies"] == 1


def test_a_request_sent_ahead_gets_its_reply_later_and_a_told_one_none():
    lc = lcm.LCM("memq://")
    node = Node("caregiver", lc=lc, heartbeat_period_s=None)
    requester = Requester(node, ACTION, STEP_RESULT, step_result_t, timeout_s=0.05, retries=0,
                          start_seq=10)
    requests: list[int] = []

    def answer(channel, data):
        request = decode_exact(action_t, data)
        requests.append(request.seq)
        if request.action != 2:  # action 2 stands for a hint: never answered
            lc.publish(STEP_RESULT, step_result(seq=request.seq, reward=request.action).encode())

    lc.subscribe(ACTION, answer)
    got: list[tuple[int, float]] = []
    first = action_t()
    first.action = 1
    assert requester.send_ahead(first, lambda r: got.append((r.seq, r.reward))) == 10
    hint = action_t()
    hint.action = 2
    requester.tell(hint)
    assert got == []  # nothing waits: the reply comes in a later spin
    reply = requester.request(action_t())  # its reply comes after the one sent ahead
    assert requests == [10, 11, 12]
    assert got == [(10, 1.0)] and (reply.seq, reply.reward) == (12, 0.0)
    assert requester.stats["stale_replies"] == 0 and requester.stats["sent_ahead"] == 1


def test_a_request_sent_ahead_while_another_is_asked_again_gets_a_seq_of_its_own():
    from lexlcm.bus.faults import PatientRequester

    lc = lcm.LCM("memq://")
    node = Node("caregiver", lc=lc, heartbeat_period_s=None)
    requester = PatientRequester(node, ACTION, STEP_RESULT, step_result_t, timeout_s=0.05,
                                 retries=0, start_seq=10)
    seqs: list[int] = []

    def answer(channel, data):
        request = decode_exact(action_t, data)
        seqs.append(request.seq)
        if request.seq == 10 and seqs.count(10) == 2:  # asked again: send one ahead meanwhile
            requester.send_ahead(action_t(), lambda reply: None)
        lc.publish(STEP_RESULT, step_result(seq=request.seq).encode())

    lc.subscribe(ACTION, answer)
    first = action_t()
    requester.request(first)  # seq 10
    requester.request_patiently(first, resend=True)  # 10 again; 11 goes ahead meanwhile
    requester.request(action_t())
    assert seqs == [10, 10, 11, 12]


def test_requester_gives_up_when_the_node_is_stopped():
    lc = lcm.LCM("memq://")
    node = Node("learner", lc=lc, heartbeat_period_s=None)
    requester = Requester(node, ACTION, STEP_RESULT, step_result_t, timeout_s=30.0, start_seq=1)
    node.stop()

    with pytest.raises(NodeStopped, match="seq 1"):
        requester.request(action_t())
    assert node.counters[ACTION].published == 1


def seeded_drop(fraction: float, seed: int, channels: set[str]):
    """The fault-injection seam in use: lose a seeded fraction of payloads on some channels."""
    rng = np.random.default_rng(seed)
    lost: list[str] = []

    def wrap(inner):
        def publish(channel: str, data: bytes) -> None:
            if channel in channels and rng.random() < fraction:
                lost.append(channel)
                return
            inner(channel, data)
        return publish

    return wrap, lost


def test_lockstep_survives_seeded_loss_without_acting_twice():
    lc = lcm.LCM("memq://")
    drop_requests, lost_requests = seeded_drop(0.3, seed=1, channels={ACTION})
    drop_replies, lost_replies = seeded_drop(0.3, seed=2, channels={STEP_RESULT})
    learner = Node("learner", lc=lc, heartbeat_period_s=None, publish_wrapper=drop_requests)
    world_node = Node("world", lc=lc, heartbeat_period_s=None, publish_wrapper=drop_replies)
    world = CountingWorld()
    replier = Replier(world_node, ACTION, action_t, STEP_RESULT, world.act)
    requester = Requester(learner, ACTION, STEP_RESULT, step_result_t, timeout_s=0.01,
                          retries=20, start_seq=1)

    rewards = [requester.request(action_t()).reward for _ in range(30)]

    assert world.calls == list(range(1, 31))  # every seq acted on exactly once, in order
    assert rewards == [float(n) for n in range(1, 31)]
    assert lost_requests and lost_replies  # the seam really dropped messages
    assert requester.stats["retries"] == len(lost_requests) + len(lost_replies)
    assert replier.stats["replayed"] == len(lost_replies)


# ---------------------------------------------------------------------------- URLs, heartbeats, life cycle

URL_CASES = {
    "explicit_wins": ("memq://", {"LCM_DEFAULT_URL": "udpm://239.255.76.67:7000"}, "memq://"),
    "env_when_none": (None, {"LCM_DEFAULT_URL": "udpm://239.255.76.67:7000"},
                      "udpm://239.255.76.67:7000"),
    "default_when_unset": (None, {}, DEFAULT_URL),
    "default_when_env_empty": ("", {"LCM_DEFAULT_URL": ""}, DEFAULT_URL),
}


@pytest.mark.parametrize("url, environ, expected", URL_CASES.values(), ids=URL_CASES.keys())
def test_resolve_url(url, environ, expected):
    assert resolve_url(url, environ=environ) == expected


def test_default_url_is_host_local_with_a_large_receive_buffer():
    assert "ttl=0" in DEFAULT_URL and "recv_buf_size=2097152" in DEFAULT_URL


def test_node_opens_the_url_from_the_environment(monkeypatch):
    monkeypatch.setenv("LCM_DEFAULT_URL", "memq://")
    with Node("n", heartbeat_period_s=None) as node:
        got: list[int] = []
        node.subscribe(LABEL, label_t, lambda ch, m: got.append(m.seq))
        label = label_t()
        label.word = "ball"  # a LABEL word is never empty (else malformed)
        label.seq = 3
        node.publish(LABEL, label)
        node.spin_once(0)
    assert node.url == "memq://" and got == [3]


def test_heartbeats_follow_the_injected_clock(fake_clock):
    lc = lcm.LCM("memq://")
    node = Node("learner", lc=lc, clock=fake_clock, heartbeat_period_s=1.0)
    node.state = "in_trial"
    beats: list[heartbeat_t] = []
    node.subscribe(HEARTBEAT, heartbeat_t, lambda ch, m: beats.append(m))

    node.spin_once(0)          # t=0: first heartbeat at once (seq 0)
    fake_clock.advance(0.5)
    node.spin_once(0)          # t=0.5: not due; delivers seq 0
    fake_clock.advance(0.5)
    node.spin_once(0)          # t=1.0: due (seq 1)
    node.spin_once(0)          # delivers seq 1

    assert [b.seq for b in beats] == [0, 1]
    assert beats[0].node == "learner" and beats[0].pid == os.getpid() and beats[0].state == "in_trial"
    counters = dict(zip(beats[1].counter_names, beats[1].counter_values))
    assert counters["HEARTBEAT:published"] == 1 and counters["HEARTBEAT:delivered"] == 1
    assert beats[1].n_counters == len(beats[1].counter_names)


def test_heartbeat_monitor_notices_a_restart(fake_clock):
    lc = lcm.LCM("memq://")
    node = Node("supervisor", lc=lc, clock=fake_clock, heartbeat_period_s=None)
    monitor = HeartbeatMonitor(node, timeout_s=2.0)
    for seq, pid in ((0, 100), (1, 100), (0, 101)):  # the peer died and came back
        beat = heartbeat_t()
        beat.node, beat.seq, beat.pid = "world", seq, pid
        node.publish(HEARTBEAT, beat)
        node.spin_once(0)

    assert monitor.peers()["world"].restarts == 1
    fake_clock.advance(2.0)
    assert monitor.is_alive("world")  # exactly at the timeout: still alive
    fake_clock.advance(0.001)
    assert not monitor.is_alive("world")


def test_heartbeat_monitor_tells_of_a_new_peer_and_of_a_restart_only(fake_clock):
    lc = lcm.LCM("memq://")
    node = Node("learner", lc=lc, clock=fake_clock, heartbeat_period_s=None)
    heard: list[str] = []
    HeartbeatMonitor(node, timeout_s=2.0, on_peer=heard.append)
    for name, seq, pid in (("caregiver", 0, 100), ("caregiver", 1, 100), ("world", 0, 7),
                           ("caregiver", 2, 100), ("caregiver", 0, 101), ("world", 1, 7)):
        beat = heartbeat_t()
        beat.node, beat.seq, beat.pid = name, seq, pid
        node.publish(HEARTBEAT, beat)
        node.spin_once(0)

    assert heard == ["caregiver", "world", "caregiver"]  # first heard, first heard, restarted


def test_learner_node_answers_a_new_caregiver_with_its_status_at_once():
    """The caregiver waits for the learner's status before anything else: a learner that
    started first tells a caregiver that appears without waiting for its next period."""
    from lexlcm.bus.node import LEARNER_STATUS
    from lexlcm.config.loader import load_config
    from lexlcm.msgs import learner_status_t
    from lexlcm.nodes.learner import LearnerNode

    lc = lcm.LCM("memq://")
    learner = LearnerNode(load_config(None), node=Node("learner", lc=lc,
                                                       heartbeat_period_s=None))
    caregiver = Node("caregiver", lc=lc, heartbeat_period_s=None)
    statuses: list[int] = []
    caregiver.subscribe(LEARNER_STATUS, learner_status_t, lambda ch, m: statuses.append(m.seq))
    caregiver.publish_heartbeat()
    caregiver.spin_once(0)
    assert len(statuses) == 1
    caregiver.publish_heartbeat()  # heard before: no status for it
    caregiver.spin_once(0)
    assert len(statuses) == 1
    learner.node.close()


def test_prefixes_isolate_channels_and_names_are_not_patterns():
    lc = lcm.LCM("memq://")
    robot1 = Node("a", lc=lc, prefix="robot1/", heartbeat_period_s=None)
    robot2 = Node("b", lc=lc, prefix="robot2/", heartbeat_period_s=None)
    seen1: list[tuple[str, int]] = []
    seen2: list[int] = []
    dotted: list[int] = []
    robot1.subscribe(LABEL, label_t, lambda ch, m: seen1.append((ch, m.seq)))
    robot2.subscribe(LABEL, label_t, lambda ch, m: seen2.append(m.seq))
    robot1.subscribe("A.B", label_t, lambda ch, m: dotted.append(m.seq))
    for channel, seq in ((LABEL, 1), ("AxB", 2), ("A.B", 3)):
        label = label_t()
        label.word = "ball"  # a LABEL word is never empty (else malformed)
        label.seq = seq
        robot1.publish(channel, label)
    drain(lc)

    assert seen1 == [(LABEL, 1)] and seen2 == []  # handlers get the channel without prefix
    assert dotted == [3]  # "A.B" is a name: "AxB" does not match it


def test_replay_from_a_log_file_through_a_node(tmp_path):
    path = tmp_path / "run.lcmlog"
    log = lcm.EventLog(str(path), "w")
    for seq in range(5):
        log.write_event(seq * 1000, "replay/" + STEP_RESULT, step_result(seq=seq).encode())
    log.close()
    node = Node("replayer", url=f"file://{path}?speed=0", prefix="replay/", heartbeat_period_s=None)
    got: list[int] = []
    node.subscribe(STEP_RESULT, step_result_t, lambda ch, m: got.append(m.seq))

    with pytest.raises(TransportError, match="LCM handle failed"):
        for _ in range(100):  # the end of the log is reported as a TransportError
            node.spin_once(0.1)

    assert got == [0, 1, 2, 3, 4]


def test_closed_node_refuses_use_and_unsubscribes():
    lc = lcm.LCM("memq://")
    node = Node("n", lc=lc, heartbeat_period_s=None)
    sub = node.subscribe(LABEL, label_t, lambda ch, m: None)
    node.close()
    node.close()  # idempotent

    assert not sub.active
    with pytest.raises(TransportError, match="closed"):
        node.spin_once(0)
    with pytest.raises(TransportError, match="closed"):
        node.publish(LABEL, label_t())


@pytest.mark.parametrize("queue", ["shallow", 0, -3, True], ids=["unknown_word", "zero", "negative", "bool"])
def test_subscribe_refuses_bad_queue_policies(queue):
    node = Node("n", lc=lcm.LCM("memq://"), heartbeat_period_s=None)
    with pytest.raises(ValueError, match="queue must be"):
        node.subscribe(LABEL, label_t, lambda ch, m: None, queue=queue)


def test_subscribe_refuses_a_non_message_type():
    node = Node("n", lc=lcm.LCM("memq://"), heartbeat_period_s=None)
    with pytest.raises(TypeError, match="generated LCM message class"):
        node.subscribe(LABEL, dict, lambda ch, m: None)


def test_counters_are_a_snapshot():
    node = Node("n", lc=lcm.LCM("memq://"), heartbeat_period_s=None)
    node.subscribe(LABEL, label_t, lambda ch, m: None)
    snapshot = node.counters
    snapshot[LABEL].received = 99
    assert node.counters[LABEL] == ChannelCounters()


def test_decode_problems_are_logged_at_a_limited_rate(caplog, fake_clock):
    lc = lcm.LCM("memq://")
    node = Node("n", lc=lc, clock=fake_clock, heartbeat_period_s=None)
    node.subscribe(STEP_RESULT, step_result_t, lambda ch, m: None)
    caplog.set_level("WARNING", logger="lexlcm.bus.node")

    for _ in range(10):
        lc.publish(STEP_RESULT, b"\x00" * 20)
    node.spin_once(0)
    first = [r.getMessage() for r in caplog.records]
    fake_clock.advance(5.0)  # LOG_INTERVAL_S later
    lc.publish(STEP_RESULT, b"\x00" * 20)
    node.spin_once(0)
    later = [r.getMessage() for r in caplog.records][len(first):]

    assert node.counters[STEP_RESULT].decode_errors == 11
    assert len(first) == 1 and "STEP_RESULT" in first[0] and "unknown fingerprint" in first[0]
    assert len(later) == 1 and "+9 similar" in later[0]
