"""Faults on purpose and faults survived: injection wrappers and the recovery helpers of issue 7.

Injection (for tests, tools and ``lcm.drop_fraction``):

* :class:`SeededDropper` is a publish wrapper (the seam of
  :class:`lexlcm.bus.node.Node`) that loses a seeded fraction of payloads. With
  ``lcm.drop_fraction`` / ``lcm.drop_seed`` in the config every node of a run
  wraps its publish with one (:func:`publish_wrapper_from_config`), so requests
  and replies are lost in both directions.
* :func:`garbage_payloads` and :func:`flood` make payloads no node may accept:
  random bytes, real messages cut short, real messages with bytes appended
  (and a few very large blobs), and real messages of another channel's type.
  Each payload comes with the counter it must raise in a receiving node
  (``decode_errors``, ``truncated`` or ``wrong_type``), so a test can check
  that the nodes' heartbeat counters account for every one.

Recovery (used by the learner and caregiver nodes):

* :class:`PatientRequester` asks like :class:`lexlcm.bus.node.Requester` but, when
  an answer does not come, keeps re-sending the *same* request (same seq, same
  bytes) until a policy gives up, so a peer that is slow, paused or being
  restarted is waited out, and a replier that already acted answers from its
  memory instead of acting twice.
* The learner's ``state`` strings that the caregiver reads to know whether the
  trial it started is running, waiting or abandoned (:func:`trial_state`,
  :func:`abandoned_state`, :func:`parse_learner_state`).
"""

from __future__ import annotations

import re
import time
import zlib
from collections import Counter
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from lexlcm.bus.node import NodeStopped, Requester
from lexlcm.bus.transport import (
    MessageDecodeError,
    PublishFn,
    decode_exact,
    known_message_types,
)
from lexlcm.errors import TransportError

# ---------------------------------------------------------------------------- dropping


class SeededDropper:
    """A publish wrapper that loses each payload with probability ``fraction``.

    The draws come from a generator seeded by ``seed`` (one draw per payload, in
    publication order), so the same publications lose the same payloads.

    Args:
        fraction: probability in [0, 1) of losing a payload.
        seed: seed of the draws (an int or a sequence of ints).
        channels: full channel names (a regular expression) subject to loss;
            default: every channel.

    Attributes:
        dropped: payloads lost, by full channel name.
        passed: payloads let through, by full channel name.
    """

    def __init__(self, fraction: float, seed: Any = 0, *, channels: str | None = None):
        if not 0.0 <= float(fraction) < 1.0:
            raise ValueError(f"fraction must be in [0, 1), got {fraction!r}")
        self.fraction = float(fraction)
        self.rng = np.random.default_rng(seed)
        self.pattern = re.compile(channels) if channels is not None else None
        self.dropped: Counter[str] = Counter()
        self.passed: Counter[str] = Counter()

    def __call__(self, inner: PublishFn) -> PublishFn:
        def publish(full_channel: str, data: bytes) -> None:
            subject = self.pattern is None or self.pattern.fullmatch(full_channel) is not None
            if subject and self.rng.random() < self.fraction:
                self.dropped[full_channel] += 1
                return
            self.passed[full_channel] += 1
            inner(full_channel, data)

        return publish

    def heartbeat_counters(self) -> dict[str, int]:
        """``{"faults:dropped": n, "faults:passed": n}`` for a node's heartbeat."""
        return {"faults:dropped": sum(self.dropped.values()),
                "faults:passed": sum(self.passed.values())}


def node_seed(seed: int, node_name: str) -> list[int]:
    """A seed of its own for each node of a run: ``[seed, crc32(name)]``."""
    return [int(seed), zlib.crc32(node_name.encode())]


def publish_wrapper_from_config(lcm_config: Mapping[str, Any],
                                node_name: str) -> SeededDropper | None:
    """The dropper ``lcm.drop_fraction`` / ``drop_seed`` / ``drop_channels`` ask for, or None.

    Each node gets its own stream (:func:`node_seed`), so the nodes of a run do
    not lose the same positions of their traffic.
    """
    fraction = float(lcm_config.get("drop_fraction", 0.0) or 0.0)
    if fraction <= 0.0:
        return None
    channels = lcm_config.get("drop_channels")
    if channels is not None:
        channels = re.escape(lcm_config.get("prefix", "")) + f"(?:{channels})"
    return SeededDropper(fraction, node_seed(int(lcm_config.get("drop_seed", 0)), node_name),
                         channels=channels)


def install_dropper(node, dropper: SeededDropper | None) -> None:
    """Make a node's heartbeats carry its dropper's counters (no-op without one)."""
    if dropper is not None:
        node.add_counter_source(dropper.heartbeat_counters)


# ---------------------------------------------------------------------------- garbage

#: The kinds of bad payload :func:`garbage_payloads` makes.
GARBAGE_KINDS = ("random", "truncated", "oversize", "wrong_type")


def sample_message(msg_type: type, rng: np.random.Generator) -> Any:
    """A valid message of ``msg_type`` with some content (arrays and strings filled in)."""
    msg = msg_type()
    for name, value in ((n, getattr(msg, n)) for n in msg.__slots__):
        if isinstance(value, bytes):
            size = int(rng.integers(1, 600))
            setattr(msg, name, rng.integers(0, 256, size, dtype=np.uint8).tobytes())
            for count in ("size", "n_bytes"):
                if count in msg.__slots__:
                    setattr(msg, count, size)
        elif isinstance(value, str):
            setattr(msg, name, "x" * int(rng.integers(0, 20)))
    return msg


def _classify(msg_type: type, data: bytes) -> str | None:
    try:
        decode_exact(msg_type, data)
    except MessageDecodeError as e:
        return e.failure.value
    return None


def garbage_payloads(msg_type: type, n: int, rng: np.random.Generator, *,
                     big_every: int = 500, big_size: int = 150_000
                     ) -> Iterator[tuple[str, str, bytes]]:
    """``n`` payloads that a subscriber of ``msg_type`` must refuse.

    Yields:
        ``(kind, counter, data)``: the kind (:data:`GARBAGE_KINDS`), the
        ``DecodeFailure`` counter (:mod:`lexlcm.bus.transport`) a receiving node must
        raise for it (``decode_errors``, ``truncated``, ``wrong_type``), and the bytes.
        One payload in ``big_every`` is an oversize blob of ``big_size`` bytes.
    """
    others = [t for t in known_message_types()
              if t._get_packed_fingerprint() != msg_type._get_packed_fingerprint()]
    made = 0
    while made < n:
        kind = GARBAGE_KINDS[made % len(GARBAGE_KINDS)]
        if kind == "random":
            data = rng.integers(0, 256, int(rng.integers(1, 400)), dtype=np.uint8).tobytes()
        elif kind == "truncated":
            whole = sample_message(msg_type, rng).encode()
            data = whole[:int(rng.integers(1, len(whole)))]
        elif kind == "oversize":
            if big_every and made % big_every == 2:
                data = rng.integers(0, 256, big_size, dtype=np.uint8).tobytes()
            else:
                data = sample_message(msg_type, rng).encode() + rng.integers(
                    0, 256, int(rng.integers(1, 2000)), dtype=np.uint8).tobytes()
        else:
            other = others[int(rng.integers(len(others)))]
            data = sample_message(other, rng).encode()
        counter = _classify(msg_type, data)
        if counter is None:  # vanishingly rare: random bytes that decode; not garbage
            continue
        made += 1
        yield kind, counter, data


@dataclass
class FloodReport:
    """What :func:`flood` sent.

    Attributes:
        sent: payloads by channel (without prefix), by the counter they must raise.
        kinds: payloads by kind.
        bytes_sent: total payload bytes.
        seconds: time the flood took.
    """

    sent: dict[str, Counter]
    kinds: Counter
    bytes_sent: int
    seconds: float

    @property
    def total(self) -> int:
        return sum(sum(c.values()) for c in self.sent.values())


def flood(publish_raw: Callable[[str, bytes], None], channel_types: Mapping[str, type], n: int,
          seed: int = 0, *, rate_hz: float = 4000.0, byte_rate: float = 20e6,
          clock: Callable[[], float] = time.monotonic,
          sleep: Callable[[float], None] = time.sleep) -> FloodReport:
    """Publish ``n`` bad payloads spread over the channels, at a bounded rate.

    Args:
        publish_raw: ``publish_raw(channel, data)`` (e.g. ``Node.publish_raw``).
        channel_types: channel (without prefix) -> the type its subscribers expect.
        n: total payloads (shared equally, round robin).
        seed: seed of the payloads.
        rate_hz, byte_rate: pacing, so that the receivers' socket buffers are
            never overrun (a payload lost by the kernel would not be counted).
    """
    rng = np.random.default_rng(seed)
    channels = list(channel_types)
    per = {ch: n // len(channels) + (1 if i < n % len(channels) else 0)
           for i, ch in enumerate(channels)}
    streams = {ch: garbage_payloads(channel_types[ch], per[ch], rng) for ch in channels}
    sent = {ch: Counter() for ch in channels}
    kinds: Counter = Counter()
    total_bytes = 0
    t0 = clock()
    budget_s = 0.0
    remaining = dict(per)
    while any(remaining.values()):
        for ch in channels:
            if not remaining[ch]:
                continue
            kind, counter, data = next(streams[ch])
            publish_raw(ch, data)
            remaining[ch] -= 1
            sent[ch][counter] += 1
            kinds[kind] += 1
            total_bytes += len(data)
            budget_s += max(1.0 / rate_hz, len(data) / byte_rate)
            ahead = budget_s - (clock() - t0)
            if ahead > 0.002:
                sleep(ahead)
    return FloodReport(sent=sent, kinds=kinds, bytes_sent=total_bytes, seconds=clock() - t0)


# ---------------------------------------------------------------------------- patience


class PatientRequester(Requester):
    """A :class:`~lexlcm.bus.node.Requester` that waits out a silent peer.

    :meth:`request_patiently` sends a request, and after every ``timeout_s``
    without its reply sends the *same* request again (same seq, same bytes),
    asking ``on_silence`` each time whether to go on. A replier that acted on
    an earlier copy answers a repeated seq from its memory, so nothing is done
    twice; a replier that restarted meanwhile acts on it once. Statistics stay
    those of :class:`Requester`: one ``request`` per distinct request, one
    ``retry`` per repeated send, one ``failure`` per request given up.
    """

    def request_patiently(self, msg: Any, *,
                          on_silence: Callable[[int, float], str | None] | None = None,
                          patience_s: float | None = None, resend: bool = False) -> Any:
        """Send ``msg`` (a new seq, or with ``resend`` the seq it carries) until answered.

        Args:
            msg: the request.
            on_silence: ``on_silence(silent_attempts, waited_s)`` after each
                unanswered attempt; returns None to send again, or the reason to give up.
            patience_s: give up after this many seconds (when ``on_silence`` did not).
            resend: send ``msg`` again with the seq it already carries (ask for a
                reply, or the payloads that went with it, once more).

        Raises:
            TransportError: given up (the message names the channels, the seq and why).
            NodeStopped: the node was stopped while waiting.
        """
        t0 = self.node.clock()
        seq = getattr(msg, self.seq_field) if resend else None
        silent = 0
        while True:
            try:
                return self.request(msg, retries=0, seq=seq)
            except NodeStopped:
                raise
            except TransportError as e:
                error = e
                # Requester counted this attempt as a failed request; it was one attempt.
                self.stats["failures"] -= 1
            finally:
                if seq is not None:
                    # A repeated send of one request, not a new request.
                    self.stats["requests"] -= 1
                    self.stats["retries"] += 1
            seq = getattr(msg, self.seq_field)
            silent += 1
            waited = self.node.clock() - t0
            reason = on_silence(silent, waited) if on_silence is not None else None
            if reason is None and patience_s is not None and waited >= patience_s:
                reason = f"no reply for {waited:.1f} s"
            if reason is not None:
                self.stats["failures"] += 1
                raise TransportError(f"{error}; gave up after {silent} silent attempts: "
                                     f"{reason}") from error


# ---------------------------------------------------------------------------- learner states

#: Learner ``state`` strings (LEARNER_STATUS.state and its heartbeat), read by the caregiver.
STATE_IDLE = "idle"
STATE_WORLD_LOST = "idle: waiting for the world (heartbeat lost)"
_TRIAL_RE = re.compile(r"^trial (?P<trial>-?\d+) start (?P<start>-?\d+)(?:: (?P<note>.*))?$")
_ABANDONED_RE = re.compile(r"^abandoned trial (?P<trial>-?\d+) start (?P<start>-?\d+)"
                           r"(?:: (?P<note>.*))?$")
_LABEL_RE = re.compile(r"^label (?P<label>-?\d+): waiting for frame (?P<frame>-?\d+)$")


def trial_state(trial_id: int, control_seq: int, note: str = "") -> str:
    """``trial T start C`` (running the trial the command with seq C started), ``: note``."""
    text = f"trial {int(trial_id)} start {int(control_seq)}"
    return f"{text}: {note}" if note else text


def abandoned_state(trial_id: int, control_seq: int, reason: str) -> str:
    """``abandoned trial T start C: reason`` (the partial trial was undone)."""
    return f"abandoned trial {int(trial_id)} start {int(control_seq)}: {reason}"


def label_wait_state(label_seq: int, frame_seq: int) -> str:
    """``label S: waiting for frame F`` (the frame the label names has not arrived)."""
    return f"label {int(label_seq)}: waiting for frame {int(frame_seq)}"


@dataclass(frozen=True)
class LearnerState:
    """A parsed learner state string.

    Attributes:
        kind: ``"trial"``, ``"abandoned"``, ``"label_wait"`` or ``"other"``.
        trial_id, control_seq: of ``trial``/``abandoned`` states (else None).
        label_seq, frame_seq: of ``label_wait`` states (else None).
        note: the text after the colon, if any.
    """

    kind: str
    trial_id: int | None = None
    control_seq: int | None = None
    label_seq: int | None = None
    frame_seq: int | None = None
    note: str = ""


def parse_learner_state(state: str) -> LearnerState:
    """Inverse of :func:`trial_state`, :func:`abandoned_state` and :func:`label_wait_state`."""
    for kind, pattern in (("trial", _TRIAL_RE), ("abandoned", _ABANDONED_RE)):
        m = pattern.match(state or "")
        if m:
            return LearnerState(kind, trial_id=int(m["trial"]), control_seq=int(m["start"]),
                                note=m["note"] or "")
    m = _LABEL_RE.match(state or "")
    if m:
        return LearnerState("label_wait", label_seq=int(m["label"]), frame_seq=int(m["frame"]))
    return LearnerState("other", note=state or "")


__all__ = [
    "FloodReport", "GARBAGE_KINDS", "LearnerState", "PatientRequester",
    "STATE_IDLE", "STATE_WORLD_LOST", "SeededDropper", "abandoned_state", "flood",
    "garbage_payloads", "install_dropper", "label_wait_state", "node_seed",
    "parse_learner_state", "publish_wrapper_from_config", "sample_message", "trial_state",
]
