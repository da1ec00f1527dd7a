"""The runtime every lexlcm process stands on: typed LCM publish/subscribe, heartbeats, lockstep requests.

A :class:`Node` owns (or borrows) one ``lcm.LCM`` instance and a channel prefix.
It publishes generated message objects, delivers decoded messages to handlers,
and never lets a bad payload or a failing handler stop its loop: each problem
is counted per channel (:class:`ChannelCounters`) and logged at a limited rate.

Life cycle of a node, in the order its methods are called::

    node = Node("learner", url=cfg_url, prefix="robot1/")
    node.install_signal_handlers()            # SIGINT/SIGTERM -> node.stop()
    node.subscribe(CAMERA, camera_frame_t, on_frame, queue="deep")   # on_frame(channel, frame)
    node.spin(until=lambda: done)             # or node.spin_once(timeout_s) in your own loop
    node.close()                              # unsubscribes, restores signal handlers

Threading: one thread spins (LCM raises if two threads handle at once);
``publish`` may be called from any thread.

Queues. LCM keeps a queue per subscription between its receive thread and
``handle()``; when it is full LCM silently drops the *newest* message. So every
subscription gets a deep LCM queue, and the policy is applied here:

* ``queue="deep"``: every message is delivered, in arrival order, during the
  spin that handles it (LCM queue capacity :data:`DEEP_QUEUE_CAPACITY`).
* ``queue=<int n>``: the same, with an LCM queue of ``n`` messages; past that,
  LCM drops new messages (use it to bound the memory of a large-message stream).
* ``queue="latest"``: only the newest message not yet delivered is kept; it is
  delivered after the spin has drained every queued message, so a latest-only
  subscription sees no stale messages but loses order relative to deep ones.
  Each overwritten message counts in ``dropped_latest``. This holds for bursts of
  up to :data:`LATEST_QUEUE_CAPACITY` messages between two spins; past that LCM
  itself drops the newest ones (a regression test pins this limit).

``subscribe(..., capacity=n)`` overrides the LCM queue capacity of either policy.

Lockstep stepping uses :class:`Requester` (asks, waits, retries with the same
seq) and :class:`Replier` (answers, caches answers by seq so a retry is
answered from memory without acting twice). See ``lcmtypes/PROTOCOL.md``.
"""

from __future__ import annotations

import logging
import os
import re
import signal
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any

from lexlcm.bus.process import die_with_parent
from lexlcm.bus.transport import (
    SELF_TEST_CHANNEL,
    MessageDecodeError,
    PublishWrapper,
    decode_exact,
    open_lcm,
    resolve_url,
)
from lexlcm.errors import TransportError
from lexlcm.msgs import (
    action_t,
    camera_frame_t,
    heartbeat_t,
    label_answer_t,
    label_batch_answer_t,
    label_batch_query_t,
    label_query_t,
    label_t,
    learner_status_t,
    step_result_t,
    trial_event_t,
    world_control_t,
)

log = logging.getLogger(__name__)

# Channel names (without prefix); PROTOCOL.md describes each one.
CAMERA = "CAMERA"
ACTION = "ACTION"
STEP_RESULT = "STEP_RESULT"
WORLD_CONTROL = "WORLD_CONTROL"
TRIAL_EVENT = "TRIAL_EVENT"
LABEL = "LABEL"
LABEL_QUERY = "LABEL_QUERY"
LABEL_ANSWER = "LABEL_ANSWER"
LABEL_BATCH_QUERY = "LABEL_BATCH_QUERY"
LABEL_BATCH_ANSWER = "LABEL_BATCH_ANSWER"
LEARNER_STATUS = "LEARNER_STATUS"
HEARTBEAT = "HEARTBEAT"

#: The message type carried by each channel of the protocol.
CHANNEL_TYPES: dict[str, type] = {
    CAMERA: camera_frame_t,
    ACTION: action_t,
    STEP_RESULT: step_result_t,
    WORLD_CONTROL: world_control_t,
    TRIAL_EVENT: trial_event_t,
    LABEL: label_t,
    LABEL_QUERY: label_query_t,
    LABEL_ANSWER: label_answer_t,
    LABEL_BATCH_QUERY: label_batch_query_t,
    LABEL_BATCH_ANSWER: label_batch_answer_t,
    LEARNER_STATUS: learner_status_t,
    HEARTBEAT: heartbeat_t,
}

#: LCM queue capacity of ``queue="deep"`` subscriptions (LCM's default of 30
#: drops a burst of a few hundred milliseconds of camera frames).
DEEP_QUEUE_CAPACITY = 10_000
#: LCM queue capacity of ``queue="latest"`` subscriptions. LCM drops the *newest*
#: message when the queue is full, so this bounds the burst (messages between two
#: spins) after which "latest" stops being the newest: 1024 is 34 s of a 30 Hz
#: camera, at the price of up to 236 MB of 230 KB frames held by a stalled loop.
LATEST_QUEUE_CAPACITY = 1024
#: At most this many messages are handled by one ``spin_once`` so that a flood
#: cannot keep it from returning (heartbeats, stop requests).
MAX_MESSAGES_PER_SPIN = 10_000
#: Longest single wait inside ``spin``/``Requester``, seconds, so that stop
#: requests and heartbeats are noticed promptly.
POLL_S = 0.05
#: Minimum interval between two log lines about the same (channel, problem).
LOG_INTERVAL_S = 5.0


def utime_now() -> int:
    """Wall-clock time in microseconds since the Unix epoch (the ``utime`` convention)."""
    return time.time_ns() // 1000


@dataclass
class ChannelCounters:
    """What happened on one channel (name without prefix), summed over its subscriptions.

    Attributes:
        received: payloads LCM handed to a subscription (self-test excluded).
        delivered: messages passed to a handler (including handlers that raised).
        decode_errors: payloads refused as malformed (garbage, unknown type, bad lengths, trailing bytes).
        truncated: payloads that ended early (a real message cut short).
        wrong_type: payloads of another known message type.
        handler_errors: handler calls that raised an exception.
        dropped_latest: messages of a latest-only subscription replaced by a newer one before delivery.
        published: messages this node published on the channel (including ones a
            publish wrapper then dropped).
    """

    received: int = 0
    delivered: int = 0
    decode_errors: int = 0
    truncated: int = 0
    wrong_type: int = 0
    handler_errors: int = 0
    dropped_latest: int = 0
    published: int = 0

    def as_dict(self) -> dict[str, int]:
        """The counters as ``{name: value}``, in declaration order."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


COUNTER_NAMES: tuple[str, ...] = tuple(f.name for f in fields(ChannelCounters))


class NodeStopped(TransportError):
    """The node was asked to stop (signal or ``stop()``) while a request was waiting."""


class _RateLimitedLog:
    """Logs a given key at most once per interval, reporting how many were suppressed."""

    def __init__(self, logger: logging.Logger, interval_s: float, clock: Callable[[], float]):
        self._logger = logger
        self._interval_s = interval_s
        self._clock = clock
        self._last: dict[tuple, float] = {}
        self._suppressed: dict[tuple, int] = {}

    def __call__(self, key: tuple, level: int, message: str, *, exc_info: bool = False) -> None:
        now = self._clock()
        last = self._last.get(key)
        if last is not None and now - last < self._interval_s:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        suppressed = self._suppressed.pop(key, 0)
        if suppressed:
            message = f"{message} (+{suppressed} similar since last report)"
        self._last[key] = now
        self._logger.log(level, message, exc_info=exc_info)


class Subscription:
    """One subscription of a :class:`Node`; returned by ``subscribe``/``subscribe_raw``.

    Attributes:
        channel: the channel name (or pattern, for raw subscriptions) without prefix.
        msg_type: the message class, or ``None`` for a raw subscription.
        queue: ``"deep"``, ``"latest"`` or the int capacity it was created with.
    """

    def __init__(self, node: "Node", channel: str, msg_type: type | None,
                 handler: Callable[..., Any], queue: str | int):
        self.channel = channel
        self.msg_type = msg_type
        self.queue = queue
        self.latest_only = queue == "latest"
        self._node = node
        self._handler = handler
        self._pending: tuple[str, bytes] | None = None  # latest-only: newest undelivered
        self._lcm_subscription: Any = None

    @property
    def active(self) -> bool:
        """True until :meth:`unsubscribe` (or the node's ``close``)."""
        return self._lcm_subscription is not None

    def unsubscribe(self) -> None:
        """Stop receiving; a pending latest-only message is discarded. Idempotent."""
        self._node._unsubscribe(self)


class Node:
    """A process's connection to the LCM bus.

    Args:
        name: the node's name in heartbeats and logs (e.g. ``"learner"``).
        url: LCM provider URL; ``None`` resolves through :func:`~lexlcm.bus.transport.resolve_url`.
        prefix: prepended to every channel name (e.g. ``"robot1/"`` gives ``robot1/CAMERA``).
        clock: monotonic seconds, for heartbeat periods, timeouts and log rate limits;
            injected by tests.
        lc: an existing ``lcm.LCM`` to use instead of opening ``url`` (several nodes
            in one process share one ``memq://`` instance this way); not closed by the
            node. Whichever of the sharing nodes spins delivers everyone's deep
            messages; latest-only messages and heartbeats wait for their own node's spin.
        heartbeat_period_s: seconds between heartbeats published from the spin
            loop; ``None`` or 0 disables them.
        publish_wrapper: fault-injection seam: called once with the node's inner
            ``publish(full_channel, payload)`` and returning the function the node
            uses instead (it may drop, delay or duplicate payloads).
        utime_clock: source of ``utime`` stamps (microseconds since the epoch).
    """

    def __init__(self, name: str, *, url: str | None = None, prefix: str = "",
                 clock: Callable[[], float] = time.monotonic, lc: Any = None,
                 heartbeat_period_s: float | None = 1.0,
                 publish_wrapper: PublishWrapper | None = None,
                 utime_clock: Callable[[], int] = utime_now):
        if not name:
            raise ValueError("node name must be a non-empty string")
        if heartbeat_period_s is not None and heartbeat_period_s < 0:
            raise ValueError(f"heartbeat_period_s must be >= 0 or None, got {heartbeat_period_s}")
        self.name = name
        self.prefix = prefix
        self.clock = clock
        self.utime_clock = utime_clock
        self.heartbeat_period_s = heartbeat_period_s or None
        #: Free-form state string sent in heartbeats.
        self.state = "running"
        if lc is None:
            self.url: str | None = resolve_url(url)
            self._lc = open_lcm(self.url)
            self._owns_lc = True
        else:
            self.url = url
            self._lc = lc
            self._owns_lc = False
        self._publish_fn = self._publish_to_lcm
        if publish_wrapper is not None:
            self._publish_fn = publish_wrapper(self._publish_to_lcm)
        self._counters: dict[str, ChannelCounters] = {}
        self._counter_sources: list[Callable[[], dict[str, int]]] = []
        self._subscriptions: list[Subscription] = []
        self._pending_latest: list[Subscription] = []
        self._stop = threading.Event()
        self._spinning = False
        self._closed = False
        self._heartbeat_seq = 0
        self._last_heartbeat: float | None = None
        self._previous_signal_handlers: dict[int, Any] = {}
        self._log = _RateLimitedLog(log, LOG_INTERVAL_S, clock)

    # ------------------------------------------------------------------ names, counters

    def full_channel(self, channel: str) -> str:
        """``prefix + channel``: the name on the wire."""
        return self.prefix + channel

    @property
    def lc(self) -> Any:
        """The underlying ``lcm.LCM`` instance."""
        return self._lc

    @property
    def counters(self) -> dict[str, ChannelCounters]:
        """A snapshot of the per-channel counters, keyed by channel name without prefix."""
        # list(): publish() may add a channel from another thread meanwhile
        return {ch: ChannelCounters(**c.as_dict()) for ch, c in list(self._counters.items())}

    def add_counter_source(self, source: Callable[[], dict[str, int]]) -> None:
        """Add counters (``{"CHANNEL:name": value}``) to every heartbeat, e.g. a Replier's."""
        self._counter_sources.append(source)

    def _count(self, channel: str) -> ChannelCounters:
        counters = self._counters.get(channel)
        if counters is None:
            counters = self._counters[channel] = ChannelCounters()
        return counters

    # ------------------------------------------------------------------ publishing

    def _publish_to_lcm(self, full_channel: str, data: bytes) -> None:
        try:
            self._lc.publish(full_channel, data)
        except (OSError, RuntimeError) as e:
            raise TransportError(f"publishing {len(data)} bytes on {full_channel!r} "
                                 f"failed: {e}") from e

    def publish(self, channel: str, msg: Any) -> None:
        """Encode and publish a message on ``prefix + channel``.

        A message whose ``utime`` is 0 is stamped with the current time first, so
        re-publishing the same object (a retry) sends the same bytes.

        Raises:
            TransportError: LCM could not send it.
        """
        if getattr(msg, "utime", None) == 0:
            msg.utime = self.utime_clock()
        self.publish_raw(channel, msg.encode())

    def publish_raw(self, channel: str, data: bytes) -> None:
        """Publish an already encoded payload on ``prefix + channel``.

        Raises:
            TransportError: the node is closed, or LCM could not send it.
        """
        if self._closed:
            raise TransportError(f"node {self.name!r} is closed: cannot publish on {channel!r}")
        self._count(channel).published += 1
        self._publish_fn(self.full_channel(channel), bytes(data))

    # ------------------------------------------------------------------ subscribing

    def subscribe(self, channel: str, msg_type: type, handler: Callable[[str, Any], Any], *,
                  queue: str | int = "deep", capacity: int | None = None) -> Subscription:
        """Deliver messages of ``msg_type`` published on ``prefix + channel`` to ``handler(channel, msg)``.

        Args:
            channel: exact channel name without prefix (not a pattern).
            msg_type: the generated message class expected on the channel; payloads
                of any other shape are counted (``decode_errors``, ``truncated``,
                ``wrong_type``) and dropped.
            handler: called as ``handler(channel, msg)`` (channel without prefix, as
                LCM's own handlers get it) for each decoded message during
                ``spin_once``; an exception it raises is counted in
                ``handler_errors`` and logged.
            queue: ``"deep"``, ``"latest"`` or an int: a deep queue of that LCM
                capacity (see module doc).
            capacity: LCM queue capacity overriding the policy's default.

        Returns:
            The :class:`Subscription`.
        """
        if not hasattr(msg_type, "decode") or not hasattr(msg_type, "_get_packed_fingerprint"):
            raise TypeError(f"msg_type must be a generated LCM message class, got {msg_type!r}")
        return self._subscribe(re.escape(self.full_channel(channel)), channel, msg_type,
                               handler, queue, capacity)

    def subscribe_raw(self, pattern: str, handler: Callable[[str, bytes], Any], *,
                      queue: str | int = "deep", capacity: int | None = None) -> Subscription:
        """Deliver raw payloads of every channel matching ``prefix + pattern`` (a regex).

        ``handler(channel, data)`` gets the channel name without prefix. LCM's
        self-test channel is never delivered nor counted.
        """
        return self._subscribe(re.escape(self.prefix) + pattern, pattern, None, handler, queue,
                               capacity)

    def _subscribe(self, lcm_pattern: str, channel: str, msg_type: type | None,
                   handler: Callable[..., Any], queue: str | int,
                   capacity: int | None) -> Subscription:
        if self._closed:
            raise TransportError(f"node {self.name!r} is closed")
        if queue == "deep":
            default = DEEP_QUEUE_CAPACITY
        elif queue == "latest":
            default = LATEST_QUEUE_CAPACITY
        elif isinstance(queue, int) and not isinstance(queue, bool) and queue > 0:
            default = queue
        else:
            raise ValueError(f"queue must be 'deep', 'latest' or a positive int, got {queue!r}")
        if capacity is None:
            capacity = default
        elif isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"capacity must be a positive int, got {capacity!r}")
        sub = Subscription(self, channel, msg_type, handler, queue)
        sub._lcm_subscription = self._lc.subscribe(
            lcm_pattern, lambda full, data: self._on_payload(sub, full, data))
        sub._lcm_subscription.set_queue_capacity(capacity)
        self._subscriptions.append(sub)
        if msg_type is not None:
            self._count(channel)  # a subscribed channel shows up in counters before traffic
        return sub

    def _unsubscribe(self, sub: Subscription) -> None:
        if sub._lcm_subscription is None:
            return
        try:
            self._lc.unsubscribe(sub._lcm_subscription)
        finally:
            sub._lcm_subscription = None
            sub._pending = None
            if sub in self._subscriptions:
                self._subscriptions.remove(sub)
            if sub in self._pending_latest:
                self._pending_latest.remove(sub)

    def _strip(self, full_channel: str) -> str:
        return full_channel[len(self.prefix):] if full_channel.startswith(self.prefix) \
            else full_channel

    def _on_payload(self, sub: Subscription, full_channel: str, data: bytes) -> None:
        """LCM callback: runs inside ``handle()``; must never raise."""
        if full_channel == SELF_TEST_CHANNEL or sub._lcm_subscription is None:
            return
        channel = self._strip(full_channel)
        self._count(channel).received += 1
        if sub.latest_only:
            if sub._pending is not None:
                self._count(sub._pending[0]).dropped_latest += 1
            else:
                self._pending_latest.append(sub)
            sub._pending = (channel, data)
        else:
            self._deliver(sub, channel, data)

    def _deliver(self, sub: Subscription, channel: str, data: bytes) -> None:
        counters = self._count(channel)
        if sub.msg_type is None:
            payload: Any = data
        else:
            try:
                payload = decode_exact(sub.msg_type, data, check_values=True)
            except MessageDecodeError as e:
                setattr(counters, e.failure.value, getattr(counters, e.failure.value) + 1)
                self._log((channel, e.failure), logging.WARNING,
                          f"{self.name}: dropped a payload on {self.full_channel(channel)!r} "
                          f"({len(data)} bytes): {e}")
                return
        counters.delivered += 1
        try:
            sub._handler(channel, payload)
        except Exception as e:  # a handler bug must not kill the node; count, log, go on
            counters.handler_errors += 1
            self._log((channel, "handler"), logging.ERROR,
                      f"{self.name}: handler for {self.full_channel(channel)!r} raised "
                      f"{type(e).__name__}: {e}", exc_info=True)

    # ------------------------------------------------------------------ the loop

    def spin_once(self, timeout_s: float = 0.0) -> int:
        """Wait up to ``timeout_s`` for traffic, handle everything queued, deliver latest-only messages.

        Also publishes a heartbeat when one is due.

        Returns:
            The number of payloads LCM handed over in this call.

        Raises:
            RuntimeError: called from inside a handler of this node.
            TransportError: LCM failed (e.g. a ``file://`` log ended).
        """
        if self._spinning:
            raise RuntimeError(f"node {self.name!r}: spin_once called from inside a handler")
        if self._closed:
            raise TransportError(f"node {self.name!r} is closed")
        self._spinning = True
        try:
            handled = self._handle(max(0, int(round(timeout_s * 1000))))
            while handled and handled < MAX_MESSAGES_PER_SPIN and self._handle(0):
                handled += 1
            pending, self._pending_latest = self._pending_latest, []
            for sub in pending:
                item, sub._pending = sub._pending, None
                if item is not None and sub._lcm_subscription is not None:
                    self._deliver(sub, *item)
        finally:
            self._spinning = False
        self._maybe_heartbeat()
        return handled

    def _handle(self, timeout_ms: int) -> int:
        try:
            status = self._lc.handle_timeout(timeout_ms)
        except OSError as first:
            # A signal interrupts LCM's select() and it reports -1 (EINTR is not
            # told apart): a stop request explains it; otherwise one retry tells a
            # transient interruption from a lasting failure (e.g. a file:// log's end).
            if self._stop.is_set():
                return 0
            try:
                status = self._lc.handle_timeout(0)
            except OSError as e:
                if self._stop.is_set():
                    return 0
                raise TransportError(f"node {self.name!r}: LCM handle failed on "
                                     f"{self.url or 'the shared LCM instance'}: {e}") from first
        if status < 0:
            raise TransportError(f"node {self.name!r}: LCM handle failed on "
                                 f"{self.url or 'the shared LCM instance'}")
        return 1 if status > 0 else 0

    def spin(self, until: Callable[[], bool] | None = None, *,
             timeout_s: float | None = None) -> bool:
        """Spin until ``until()`` is true, :meth:`stop` is called, or ``timeout_s`` passes.

        Returns:
            True if ``until`` became true (or, without ``until``, the node was
            stopped); False on timeout or, with ``until``, on stop.
        """
        deadline = None if timeout_s is None else self.clock() + timeout_s
        while True:
            if until is not None and until():
                return True
            if self._stop.is_set():
                return until is None
            wait = POLL_S
            if deadline is not None:
                remaining = deadline - self.clock()
                if remaining <= 0:
                    return False
                wait = min(wait, remaining)
            self.spin_once(wait)

    def stop(self) -> None:
        """Ask the spin loop to return (safe from signal handlers and other threads)."""
        self._stop.set()

    @property
    def stop_requested(self) -> bool:
        """True once :meth:`stop` was called (or a handled signal arrived)."""
        return self._stop.is_set()

    def install_signal_handlers(self, signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)) -> None:
        """Make SIGINT/SIGTERM call :meth:`stop`; a second signal raises ``KeyboardInterrupt``.

        Must be called from the main thread; :meth:`close` restores the previous handlers.
        """
        def on_signal(signum: int, frame: Any) -> None:
            if self._stop.is_set():
                raise KeyboardInterrupt(f"second signal {signum} while stopping")
            self.state = "stopping"
            self.stop()

        for signum in signals:
            self._previous_signal_handlers.setdefault(signum, signal.getsignal(signum))
            signal.signal(signum, on_signal)

    def close(self) -> None:
        """Unsubscribe everything and restore signal handlers. Idempotent."""
        if self._closed:
            return
        for sub in list(self._subscriptions):
            try:
                sub.unsubscribe()
            except Exception as e:  # keep closing the rest
                log.warning("%s: unsubscribing %r failed: %s", self.name, sub.channel, e)
        for signum, previous in self._previous_signal_handlers.items():
            try:
                signal.signal(signum, previous)
            except (ValueError, TypeError):  # not the main thread, or a C-level handler
                pass
        self._previous_signal_handlers.clear()
        self._closed = True
        if self._owns_lc:
            self._lc = None

    def __enter__(self) -> "Node":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ------------------------------------------------------------------ heartbeats

    def heartbeat_counters(self) -> dict[str, int]:
        """The counters a heartbeat carries: ``"CHANNEL:counter"`` for every channel, plus sources."""
        flat = {f"{ch}:{name}": value
                for ch, c in sorted(list(self._counters.items()))
                for name, value in c.as_dict().items()}
        for source in self._counter_sources:
            flat.update(source())
        return flat

    def publish_heartbeat(self) -> None:
        """Publish one heartbeat now (normally done by ``spin_once`` every period)."""
        msg = heartbeat_t()
        msg.utime = self.utime_clock()
        msg.seq = self._heartbeat_seq
        msg.node = self.name
        msg.pid = os.getpid()
        msg.state = self.state
        msg.heartbeat_period_s = float(self.heartbeat_period_s or 0.0)
        counters = self.heartbeat_counters()
        msg.n_counters = len(counters)
        msg.counter_names = list(counters)
        msg.counter_values = list(counters.values())
        self._heartbeat_seq += 1
        self._last_heartbeat = self.clock()
        self.publish(HEARTBEAT, msg)

    def _maybe_heartbeat(self) -> None:
        if self.heartbeat_period_s is None:
            return
        if self._last_heartbeat is None or \
                self.clock() - self._last_heartbeat >= self.heartbeat_period_s:
            try:
                self.publish_heartbeat()
            except TransportError as e:
                self._log((HEARTBEAT, "publish"), logging.WARNING, f"{self.name}: {e}")


@dataclass
class PeerInfo:
    """What a :class:`HeartbeatMonitor` knows about one peer.

    Attributes:
        last_heard: the monitor node's ``clock()`` when the last heartbeat was handled.
        heartbeat: the last heartbeat message.
        restarts: times the peer's pid changed or its heartbeat seq went back.
    """

    last_heard: float
    heartbeat: Any
    restarts: int = 0


class HeartbeatMonitor:
    """Tells whether named peers are alive from their heartbeats.

    Args:
        node: the node to subscribe on (its clock decides what "recently" means).
        timeout_s: a peer is alive if heard within this many seconds.
        channel: heartbeat channel (without prefix).
        on_peer: called with a peer's name when it is first heard and when it
            restarted (a node that answers newcomers at once, not at its next period).
    """

    def __init__(self, node: Node, *, timeout_s: float = 3.0, channel: str = HEARTBEAT,
                 on_peer: Callable[[str], None] | None = None):
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        self.node = node
        self.timeout_s = timeout_s
        self.on_peer = on_peer
        self._peers: dict[str, PeerInfo] = {}
        self.subscription = node.subscribe(channel, heartbeat_t, self._on_heartbeat)

    def _on_heartbeat(self, channel: str, msg: Any) -> None:
        now = self.node.clock()
        known = self._peers.get(msg.node)
        if known is None:
            self._peers[msg.node] = PeerInfo(now, msg)
        else:
            restarted = msg.pid != known.heartbeat.pid or msg.seq < known.heartbeat.seq
            known.restarts += restarted
            known.last_heard = now
            known.heartbeat = msg
            if not restarted:
                return
        if self.on_peer is not None:
            self.on_peer(msg.node)

    def is_alive(self, name: str) -> bool:
        """True if ``name`` was heard within ``timeout_s`` of the node's clock."""
        peer = self._peers.get(name)
        return peer is not None and self.node.clock() - peer.last_heard <= self.timeout_s

    def peers(self) -> dict[str, PeerInfo]:
        """Every peer heard so far (alive or not), by node name."""
        return dict(self._peers)

    def wait_alive(self, name: str, timeout_s: float) -> bool:
        """Spin the node until ``name`` is alive or ``timeout_s`` passes; returns ``is_alive``."""
        self.node.spin(until=lambda: self.is_alive(name), timeout_s=timeout_s)
        return self.is_alive(name)


#: Requests sent ahead (:meth:`Requester.send_ahead`) whose replies are still waited for.
AHEAD_MEMORY = 1024


class Requester:
    """Ask-and-wait over two channels, with retries that repeat the same seq.

    ``request(msg)`` sets ``msg.<seq_field>`` to a new seq, publishes it on
    ``request_channel`` and spins the node until a ``reply_type`` message whose
    ``<reply_seq_field>`` equals that seq arrives on ``reply_channel``. After
    ``timeout_s`` without it, the *same* message (same seq, same bytes) is sent
    again, at most ``retries`` times; then :class:`~lexlcm.errors.TransportError`
    names the channels. Replies to other seqs (late duplicates) are counted and
    ignored. Other subscriptions of the node keep being served while waiting.

    Args:
        node: the node to publish on and spin.
        request_channel, reply_channel: channel names without prefix.
        reply_type: message class of the replies.
        timeout_s: wait per attempt, seconds of the node's clock.
        retries: extra attempts after the first.
        seq_field: field of the request that carries the seq.
        reply_seq_field: field of the reply that echoes it.
        start_seq: first seq; default: microseconds since the epoch at construction,
            so that a restarted requester never reuses a seq a replier has cached.
    """

    def __init__(self, node: Node, request_channel: str, reply_channel: str, reply_type: type,
                 *, timeout_s: float = 1.0, retries: int = 3, seq_field: str = "seq",
                 reply_seq_field: str = "seq", start_seq: int | None = None):
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        self.node = node
        self.request_channel = request_channel
        self.reply_channel = reply_channel
        self.timeout_s = timeout_s
        self.retries = retries
        self.seq_field = seq_field
        self.reply_seq_field = reply_seq_field
        self.next_seq = utime_now() if start_seq is None else int(start_seq)
        self.stats = {"requests": 0, "attempts": 0, "retries": 0, "failures": 0,
                      "stale_replies": 0, "sent_ahead": 0}
        self._waiting_for: int | None = None
        self._reply: Any = None
        self._ahead: OrderedDict[int, Callable[[Any], None]] = OrderedDict()
        self.subscription = node.subscribe(reply_channel, reply_type, self._on_reply)
        node.add_counter_source(self._heartbeat_counters)

    def _heartbeat_counters(self) -> dict[str, int]:
        return {f"{self.request_channel}:requester_{k}": v for k, v in self.stats.items()}

    def _on_reply(self, channel: str, msg: Any) -> None:
        seq = getattr(msg, self.reply_seq_field)
        if self._waiting_for is not None and seq == self._waiting_for:
            if self._reply is None:
                self._reply = msg
        elif seq in self._ahead:
            self._ahead.pop(seq)(msg)
        else:
            self.stats["stale_replies"] += 1

    def tell(self, msg: Any) -> None:
        """Publish ``msg`` with a new seq and wait for nothing: a request that its
        replier never answers (a hint, such as WORLD_CONTROL PREPARE_TRIAL)."""
        setattr(msg, self.seq_field, self.next_seq)
        self.next_seq += 1
        self.node.publish(self.request_channel, msg)

    def send_ahead(self, msg: Any, on_reply: Callable[[Any], None]) -> int:
        """Publish ``msg`` with a new seq and return it at once; ``on_reply(reply)`` is
        called when its reply comes, in a later spin. Sent once: a lost request or
        reply is never answered (the caller asks again, with :meth:`request`, if it
        must know). The newest :data:`AHEAD_MEMORY` are waited for."""
        seq = self.next_seq
        self.next_seq += 1
        setattr(msg, self.seq_field, seq)
        self._ahead[seq] = on_reply
        while len(self._ahead) > AHEAD_MEMORY:
            self._ahead.popitem(last=False)
        self.stats["sent_ahead"] += 1
        self.node.publish(self.request_channel, msg)
        return seq

    def request(self, msg: Any, *, timeout_s: float | None = None,
                retries: int | None = None, seq: int | None = None) -> Any:
        """Send ``msg`` with a new seq (or ``seq``, to ask again) and return the matching reply.

        Raises:
            TransportError: no reply after all attempts (names both channels and the seq).
            NodeStopped: the node was stopped while waiting.
        """
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        retries = self.retries if retries is None else retries
        if seq is None:
            seq = self.next_seq
        # seqs only grow, whatever is sent while this one waits (tell, send_ahead)
        self.next_seq = max(self.next_seq, seq + 1)
        setattr(msg, self.seq_field, seq)
        self.stats["requests"] += 1
        self._waiting_for, self._reply = seq, None
        try:
            for attempt in range(retries + 1):
                if attempt:
                    self.stats["retries"] += 1
                    log.info("%s: no reply on %r to %r seq %d within %.3g s, retry %d of %d",
                             self.node.name, self.reply_channel, self.request_channel, seq,
                             timeout_s, attempt, retries)
                self.stats["attempts"] += 1
                self.node.publish(self.request_channel, msg)  # utime stamped once: same bytes
                deadline = self.node.clock() + timeout_s
                while self._reply is None:
                    if self.node.stop_requested:
                        raise NodeStopped(f"{self.node.name}: stopped while waiting for "
                                          f"{self.reply_channel!r} to {self.request_channel!r} "
                                          f"seq {seq}")
                    remaining = deadline - self.node.clock()
                    if remaining <= 0:
                        break
                    self.node.spin_once(min(remaining, POLL_S))
                if self._reply is not None:
                    return self._reply
            self.stats["failures"] += 1
            raise TransportError(
                f"{self.node.name}: no reply on {self.node.full_channel(self.reply_channel)!r} "
                f"to {self.node.full_channel(self.request_channel)!r} seq {seq} after "
                f"{retries + 1} attempts of {timeout_s:g} s")
        finally:
            self._waiting_for = None
            self._reply = None


#: What a Replier handler returns: the reply, or ``(channel, message)`` pairs
#: published in order (e.g. the after-action CAMERA frame, then the STEP_RESULT).
ReplyOutcome = Any


class Replier:
    """The answering side of :class:`Requester`: idempotent by seq.

    For each request on ``request_channel`` the handler is called and its
    outcome published; the published payloads are cached by the request's key
    (default: its ``seq_field``) for the last ``cache_size`` requests. When the
    same request arrives again (same key, same bytes: a retry), the cached
    payloads are re-sent and the handler is *not* called. A request with a
    cached key but different content (e.g. a restarted requester reusing seqs)
    is treated as new and counted in ``stats["conflicts"]``.

    The handler returns either the reply message (published on ``reply_channel``
    with ``reply_seq_field`` set to the request's seq), a sequence of
    ``(channel, message)`` pairs (published in order; those on ``reply_channel``
    get the seq echo too), or ``None`` (nothing published, nothing cached).

    Args:
        node: the node to subscribe and publish on.
        request_channel: channel of requests, without prefix.
        request_type: message class of requests.
        reply_channel: channel of replies, without prefix.
        handler: ``handler(request) -> ReplyOutcome``.
        cache_size: how many answered requests to remember (bounded memory).
        seq_field, reply_seq_field: the seq field of requests and of replies.
        key: ``key(request)`` identifying a request; default ``getattr(request, seq_field)``.
    """

    def __init__(self, node: Node, request_channel: str, request_type: type, reply_channel: str,
                 handler: Callable[[Any], ReplyOutcome], *, cache_size: int = 64,
                 seq_field: str = "seq", reply_seq_field: str = "seq",
                 key: Callable[[Any], Any] | None = None):
        if cache_size < 1:
            raise ValueError(f"cache_size must be >= 1, got {cache_size}")
        self.node = node
        self.request_channel = request_channel
        self.reply_channel = reply_channel
        self.handler = handler
        self.cache_size = cache_size
        self.seq_field = seq_field
        self.reply_seq_field = reply_seq_field
        self.key = key or (lambda request: getattr(request, seq_field))
        self.stats = {"requests": 0, "answered": 0, "replayed": 0, "conflicts": 0}
        # key -> (request bytes, [(channel, payload), ...]); oldest first
        self._cache: OrderedDict[Any, tuple[bytes, list[tuple[str, bytes]]]] = OrderedDict()
        self.subscription = node.subscribe(request_channel, request_type, self._on_request)
        node.add_counter_source(self._heartbeat_counters)

    def _heartbeat_counters(self) -> dict[str, int]:
        return {f"{self.request_channel}:replier_{k}": v for k, v in self.stats.items()}

    def clear(self) -> None:
        """Forget every cached reply (e.g. on a world RESET)."""
        self._cache.clear()

    def _on_request(self, channel: str, request: Any) -> None:
        self.stats["requests"] += 1
        key = self.key(request)
        request_bytes = request.encode()  # canonical: a retry re-encodes to the same bytes
        cached = self._cache.get(key)
        if cached is not None:
            if cached[0] == request_bytes:
                self._cache.move_to_end(key)
                self.stats["replayed"] += 1
                for channel, payload in cached[1]:
                    self.node.publish_raw(channel, payload)
                return
            self.stats["conflicts"] += 1
            log.warning("%s: %r request with key %r differs from the cached one: "
                        "treated as a new request", self.node.name, self.request_channel, key)
            del self._cache[key]
        outcome = self.handler(request)
        if outcome is None:
            return
        if isinstance(outcome, (list, tuple)):
            publications = list(outcome)
        else:
            publications = [(self.reply_channel, outcome)]
        seq = getattr(request, self.seq_field)
        sent: list[tuple[str, bytes]] = []
        for channel, msg in publications:
            if channel == self.reply_channel and hasattr(msg, self.reply_seq_field):
                setattr(msg, self.reply_seq_field, seq)
            if getattr(msg, "utime", None) == 0:
                msg.utime = self.node.utime_clock()
            payload = msg.encode()
            self.node.publish_raw(channel, payload)
            sent.append((channel, payload))
        self.stats["answered"] += 1
        self._cache[key] = (request_bytes, sent)
        while len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)


__all__ = [
    "CAMERA", "ACTION", "STEP_RESULT", "WORLD_CONTROL", "TRIAL_EVENT", "LABEL", "LABEL_QUERY",
    "LABEL_ANSWER", "LABEL_BATCH_QUERY", "LABEL_BATCH_ANSWER", "LEARNER_STATUS", "HEARTBEAT",
    "CHANNEL_TYPES", "COUNTER_NAMES",
    "ChannelCounters", "HeartbeatMonitor", "Node", "NodeStopped", "PeerInfo", "Replier",
    "Requester", "Subscription", "die_with_parent", "utime_now",
]
