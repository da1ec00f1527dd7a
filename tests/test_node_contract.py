"""One pub/sub and request/reply contract, run over every transport a node meets.

``memq``: test node and peer share one in-process ``memq://`` LCM instance.
``udpm``: the peer is a child process (``tests/helpers/lcm_peer.py serve``)
on real UDP multicast (``ttl=0``, test port, unique channel prefix).
Both run the same peer logic, so a difference between them is a transport bug.
"""

from __future__ import annotations

import signal

import lcm
import pytest

from lexlcm.bus.node import (
    ACTION,
    CAMERA,
    LABEL,
    LABEL_ANSWER,
    LABEL_QUERY,
    STEP_RESULT,
    HeartbeatMonitor,
    Node,
    Requester,
)
from lexlcm.bus.transport import DEFAULT_URL, decode_exact
from lexlcm.errors import TransportError
from lexlcm.msgs import (
    action_t,
    camera_frame_t,
    label_answer_t,
    label_query_t,
    label_t,
    step_result_t,
)

pytestmark = pytest.mark.timeout(120)


class InProcessPeer:
    """The peer on the test's own memq instance; it runs when the test node spins."""

    def __init__(self, lcm_peer, lc, prefix: str, drop_first_reply: bool):
        wrapper, self.dropped = None, []
        if drop_first_reply:
            wrapper, self.dropped = lcm_peer.drop_first_reply_wrapper(prefix + STEP_RESULT)
        self.node = Node("lcm_peer", lc=lc, prefix=prefix, heartbeat_period_s=0.2,
                         publish_wrapper=wrapper)
        self.world = lcm_peer.PeerWorld(self.node)

    def burst(self, count: int) -> None:
        self.world.burst(count)

    def pump(self) -> None:
        """Give the peer a turn of its own loop (heartbeats)."""
        self.node.spin_once(0)

    def summary(self) -> dict:
        return dict(self.world.summary(), dropped_replies=list(self.dropped))

    def close(self) -> None:
        self.node.close()


class ChildPeer:
    """The peer in a child process on udpm."""

    def __init__(self, spawn, url: str, prefix: str, drop_first_reply: bool):
        args = ["serve", "--url", url, "--prefix", prefix, "--heartbeat-period", "0.2"]
        if drop_first_reply:
            args.append("--drop-first-reply")
        self.child = spawn("lcm_peer.py", *args)
        self.child.expect("ready")

    def burst(self, count: int) -> None:
        self.child.send(f"burst {count}")
        self.child.expect("burst_done")

    def pump(self) -> None:
        pass  # it spins on its own

    def summary(self) -> dict:
        return self.child.request_json("summary")

    def close(self) -> None:
        self.child.send("quit")
        assert self.child.wait(20) == 0, self.child.stderr


class Bus:
    """Makes the test's node and the peer for one transport."""

    def __init__(self, kind: str, prefix: str, url: str, spawn, lcm_peer):
        self.kind = kind
        self.prefix = prefix
        self.url = url
        self._spawn = spawn
        self._lcm_peer = lcm_peer
        self._lc = lcm.LCM("memq://") if kind == "memq" else None
        self._closables: list = []

    def node(self, name: str = "tester", **kwargs) -> Node:
        kwargs.setdefault("heartbeat_period_s", None)
        if self.kind == "memq":
            node = Node(name, lc=self._lc, prefix=self.prefix, **kwargs)
        else:
            node = Node(name, url=self.url, prefix=self.prefix, **kwargs)
        self._closables.append(node)
        return node

    def peer(self, *, drop_first_reply: bool = False):
        if self.kind == "memq":
            peer = InProcessPeer(self._lcm_peer, self._lc, self.prefix, drop_first_reply)
        else:
            peer = ChildPeer(self._spawn, self.url, self.prefix, drop_first_reply)
        self._closables.append(peer)
        return peer

    def close(self) -> None:
        for item in reversed(self._closables):
            try:
                item.close()
            except Exception:
                pass


@pytest.fixture(params=["memq", pytest.param("udpm", marks=pytest.mark.udpm)])
def bus(request, unique_prefix, udpm_test_url, spawn, lcm_peer):
    b = Bus(request.param, unique_prefix, udpm_test_url, spawn, lcm_peer)
    yield b
    b.close()


def drop_first_publication(full_channel: str):
    """Publish wrapper losing the first payload of each distinct content on one channel."""
    seen: set[bytes] = set()
    dropped: list[bytes] = []

    def wrap(inner):
        def publish(channel: str, data: bytes) -> None:
            if channel == full_channel and data not in seen:
                seen.add(data)
                dropped.append(data)
                return
            inner(channel, data)
        return publish

    return wrap, dropped


def kick(trial_id: int = 7) -> action_t:
    msg = action_t()
    msg.trial_id = trial_id
    msg.action = action_t.KICK
    return msg


def test_action_is_received_decoded_and_answered_after_its_frame(bus):
    node = bus.node()
    peer = bus.peer()
    order: list[tuple[str, int]] = []
    frames: dict[int, camera_frame_t] = {}

    def on_frame(channel, frame):
        order.append((CAMERA, frame.frame_seq))
        frames[frame.frame_seq] = frame

    node.subscribe(CAMERA, camera_frame_t, on_frame)
    node.subscribe(STEP_RESULT, step_result_t, lambda ch, r: order.append((STEP_RESULT, r.frame_seq)))
    requester = Requester(node, ACTION, STEP_RESULT, step_result_t, timeout_s=2.0, retries=2,
                          start_seq=100)

    replies = [requester.request(kick(trial_id=7)) for _ in range(3)]

    assert [r.seq for r in replies] == [100, 101, 102]
    assert [r.trial_id for r in replies] == [7, 7, 7]
    # reward counts the peer's actions: 1, 2, 3 means each request acted exactly once
    assert [r.reward for r in replies] == [1.0, 2.0, 3.0]
    assert [r.frame_seq for r in replies] == [0, 1, 2]
    for seq in (0, 1, 2):
        # the frame named by the result arrived before the result, pixels intact
        assert order.index((CAMERA, seq)) < order.index((STEP_RESULT, seq))
        assert frames[seq].data == bus._lcm_peer.frame_pixels(seq)
        assert (frames[seq].width, frames[seq].height, frames[seq].encoding) == (320, 240, "rgb8")
    assert peer.summary()["acted"] == 3


def test_label_query_with_nested_image_is_answered(bus):
    node = bus.node()
    bus.peer()
    requester = Requester(node, LABEL_QUERY, LABEL_ANSWER, label_answer_t, timeout_s=2.0,
                          retries=2, seq_field="query_id", reply_seq_field="query_id",
                          start_seq=5)
    query = label_query_t()
    query.frame = bus._lcm_peer.make_frame(42)

    answer = requester.request(query)

    assert answer.query_id == 5
    assert answer.word == f"sum{sum(query.frame.data)}"
    assert (answer.path, answer.label, answer.label_output) == (label_answer_t.PATH_LABEL, 320, 240.0)
    assert list(answer.label_outputs) == [0.25, 0.75]


def test_lost_request_is_retried_with_the_same_seq(bus):
    wrapper, dropped = drop_first_publication(bus.prefix + ACTION)
    node = bus.node(publish_wrapper=wrapper)
    peer = bus.peer()
    requester = Requester(node, ACTION, STEP_RESULT, step_result_t, timeout_s=0.3, retries=3,
                          start_seq=1)

    replies = [requester.request(kick()) for _ in range(3)]

    assert [r.seq for r in replies] == [1, 2, 3]
    assert [decode_exact(action_t, d).seq for d in dropped] == [1, 2, 3]
    assert requester.stats["retries"] >= 3  # every first attempt was lost
    summary = peer.summary()
    assert summary["seqs_acted"] == [1, 2, 3]  # the retries arrived and were acted on once each


def test_lost_reply_is_answered_from_cache_without_acting_twice(bus):
    node = bus.node()
    peer = bus.peer(drop_first_reply=True)
    requester = Requester(node, ACTION, STEP_RESULT, step_result_t, timeout_s=0.3, retries=3,
                          start_seq=1)

    replies = [requester.request(kick()) for _ in range(3)]

    assert [r.seq for r in replies] == [1, 2, 3]
    assert [r.reward for r in replies] == [1.0, 2.0, 3.0]
    summary = peer.summary()
    assert summary["dropped_replies"] == [1, 2, 3]
    assert summary["acted"] == 3  # the repeated seqs never reached the action
    assert summary["replier"]["replayed"] >= 3
    assert summary["replier"]["answered"] == 3


def test_unanswered_request_raises_transport_error_naming_the_channel(bus):
    node = bus.node()
    bus.peer()
    requester = Requester(node, "NOBODY_LISTENS", "NOBODY_ANSWERS", step_result_t,
                          timeout_s=0.1, retries=2, start_seq=9)

    with pytest.raises(TransportError) as excinfo:
        requester.request(kick())

    message = str(excinfo.value)
    assert bus.prefix + "NOBODY_ANSWERS" in message and bus.prefix + "NOBODY_LISTENS" in message
    assert "seq 9" in message
    assert requester.stats["attempts"] == 3 and requester.stats["failures"] == 1
    assert node.counters["NOBODY_LISTENS"].published == 3


def test_deep_queue_gets_every_message_in_order_latest_only_the_newest(bus):
    count = 200  # well past LCM's default queue of 30
    node = bus.node()
    peer = bus.peer()
    deep: list[int] = []
    latest: list[int] = []
    node.subscribe(LABEL, label_t, lambda ch, m: deep.append(m.seq), queue="deep")
    node.subscribe(LABEL, label_t, lambda ch, m: latest.append(m.seq), queue="latest")

    peer.burst(count)  # while the test node is not spinning: everything queues up
    for _ in range(400):
        node.spin_once(0.05)
        if len(deep) == count:
            break

    assert deep == list(range(1, count + 1))
    assert latest[-1] == count
    assert len(latest) + node.counters[LABEL].dropped_latest == count
    if bus.kind == "memq":
        # memq queues synchronously: the whole burst is drained in one spin
        assert latest == [count]
    else:
        assert len(latest) < count
    assert node.counters[LABEL].received == 2 * count  # two subscriptions on the channel


def test_heartbeat_monitor_sees_the_peer_with_its_counters(bus, fake_clock):
    node = bus.node(clock=fake_clock)
    peer = bus.peer()
    monitor = HeartbeatMonitor(node, timeout_s=1.0)
    node.publish(ACTION, kick())  # fire and forget: the peer's heartbeat should count it

    def peer_counters() -> dict[str, int]:
        info = monitor.peers().get("lcm_peer")
        if info is None:
            return {}
        return dict(zip(info.heartbeat.counter_names, info.heartbeat.counter_values))

    for _ in range(200):
        peer.pump()
        node.spin_once(0.05)
        if peer_counters().get("ACTION:replier_requests", 0) >= 1:
            break

    counters = peer_counters()
    assert counters["ACTION:replier_requests"] == 1
    assert counters["ACTION:received"] == 1 and counters["CAMERA:published"] == 1
    assert monitor.peers()["lcm_peer"].heartbeat.heartbeat_period_s == 0.2
    assert monitor.is_alive("lcm_peer")
    fake_clock.advance(1.5)  # silence longer than the timeout, on the injected clock
    assert not monitor.is_alive("lcm_peer")
    assert not monitor.is_alive("never_started")


@pytest.mark.udpm
def test_full_frames_cross_processes_on_the_default_url_100_of_100(spawn, unique_prefix, lcm_peer):
    """Pins the 2 MB receive buffer in DEFAULT_URL: with the kernel default, 230 KB frames were lost."""
    count = 100
    node = Node("frame_receiver", url=DEFAULT_URL, prefix=unique_prefix, heartbeat_period_s=None)
    received: dict[int, bytes] = {}
    node.subscribe(CAMERA, camera_frame_t, lambda ch, f: received.__setitem__(f.frame_seq, f.data),
                   queue="deep")
    try:
        child = spawn("lcm_peer.py", "frames", "--url", DEFAULT_URL, "--prefix", unique_prefix,
                      "--count", str(count), "--pace-ms", "3")
        child.expect("ready")
        child.send("go")
        for _ in range(600):  # 30 s at most
            node.spin_once(0.05)
            if len(received) == count:
                break
        child.send("quit")
        assert child.wait(20) == 0, child.stderr
    finally:
        node.close()

    assert sorted(received) == list(range(count))
    assert all(received[seq] == lcm_peer.frame_pixels(seq) for seq in range(count))
    assert all(len(data) == 230_400 for data in received.values())


@pytest.mark.udpm
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_stops_a_node_cleanly(spawn, unique_prefix, udpm_test_url, signum):
    child = spawn("lcm_peer.py", "serve", "--url", udpm_test_url, "--prefix", unique_prefix)
    child.expect("ready")

    child.signal(signum)

    assert child.wait(20) == 0, child.stderr
    assert child.expect("closed") == "closed 0"  # every subscription was closed on the way out
    assert "Traceback" not in child.stderr
