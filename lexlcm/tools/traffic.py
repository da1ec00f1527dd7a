"""Synthetic traffic of every message type: sample messages and a paced publisher.

Used by the tool tests, ``tools/bench_spy.py`` and the C/Java checks, and handy
to try ``lexlcm spy`` or ``lcm-spy`` without a robot::

    python -m lexlcm.tools.traffic --duration 10            # every channel, default rates
    python -m lexlcm.tools.traffic --rates CAMERA=30,HEARTBEAT=1 --wait-go

Every message is a deterministic function of its type and index ``i``: its
sequence field is ``seq_start + i`` (so a receiver can check for gaps), the
other fields are filled so that every branch of the encoding is exercised
(non-empty strings and arrays, a nested frame in ``label_query_t``).

At exit the publisher prints one JSON object on stdout:
``{"sent": {channel: count}, "types": {channel: type}, "rates": {channel: hz},
"first_utime": {...}, "last_utime": {...}}``.
"""

from __future__ import annotations

import argparse
import heapq
import json
import sys
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from lexlcm import msgs

#: Default publishing rate of each protocol channel, Hz: the hardware camera's
#: 30 Hz, lockstep traffic at 20 Hz, the rest at 5-10 Hz.
DEFAULT_RATES: dict[str, float] = {
    "CAMERA": 30.0, "ACTION": 20.0, "STEP_RESULT": 20.0, "HEARTBEAT": 10.0,
    "TRIAL_EVENT": 5.0, "WORLD_CONTROL": 5.0, "LABEL": 5.0, "LABEL_QUERY": 5.0,
    "LABEL_ANSWER": 5.0, "LABEL_BATCH_QUERY": 5.0, "LABEL_BATCH_ANSWER": 5.0,
    "LEARNER_STATUS": 5.0,
}
#: Sample camera frames: the FireFly2's 320x240, RGB.
FRAME_WIDTH, FRAME_HEIGHT = 320, 240
#: A fixed epoch for sample ``utime`` values so that samples are reproducible.
SAMPLE_UTIME0 = 1_700_000_000_000_000

_WORDS = ("ball", "box", "cylinder", "car")


def _frame(i: int, width: int = FRAME_WIDTH, height: int = FRAME_HEIGHT) -> Any:
    frame = msgs.camera_frame_t()
    frame.utime = SAMPLE_UTIME0 + i * 33_333
    frame.frame_seq = i
    frame.camera_utime = i * 33_333
    frame.width, frame.height, frame.stride = width, height, width * 3
    frame.encoding = "rgb8"
    frame.trial_id = i // 100
    pixels = (np.arange(frame.stride * height, dtype=np.uint32) + i) % 251  # 251: prime, no row repeat
    frame.data = pixels.astype(np.uint8).tobytes()
    frame.size = len(frame.data)
    return frame


def sample_message(msg_type: type, i: int = 0, *, seq_start: int = 0) -> Any:
    """A deterministic, fully populated message of ``msg_type``, number ``i``.

    Args:
        msg_type: one of the classes of :mod:`lexlcm.msgs`.
        i: message index; changes every field that can change.
        seq_start: value of the sequence field for ``i == 0``.

    Raises:
        KeyError: ``msg_type`` is not a project type.
    """
    seq = seq_start + i
    utime = SAMPLE_UTIME0 + i * 10_000
    name = msg_type.__name__
    if name == "camera_frame_t":
        frame = _frame(i)
        frame.frame_seq = seq
        return frame
    m = msg_type()
    m.utime = utime
    if name == "action_t":
        m.seq, m.trial_id, m.action = seq, 7, i % msgs.action_t.N_ACTIONS
    elif name == "step_result_t":
        m.seq, m.trial_id, m.action, m.status = seq, 7, i % 3, msgs.step_result_t.STATUS_OK
        m.reward, m.displacement_m = 0.25 * i, 0.0125 * i + 1e-9
        m.object_lost, m.kicks_in_trial, m.steps_in_trial = i % 5 == 4, i % 6, i + 1
        m.trial_done, m.done_reason, m.frame_seq = i % 5 == 4, (1 if i % 5 == 4 else 0), 2 * i
    elif name == "heartbeat_t":
        m.seq, m.node, m.pid, m.state = seq, "learner", 4242, "running"
        m.heartbeat_period_s = 1.0
        m.counter_names = ["CAMERA:received", "CAMERA:delivered", "ACTION:published"]
        m.counter_values = [10 * i, 10 * i - 1, i]
        m.n_counters = len(m.counter_names)
    elif name == "label_answer_t":
        m.query_id, m.word, m.path, m.object_found = seq, _WORDS[i % 4], 1, True
        m.behavior, m.behavior_output, m.label, m.label_output = 1, 0.875, 2, 0.5
        m.hebbian_weight = 0.0625 * (i % 16)
        m.behavior_outputs = [0.1, 0.875, 0.3 + i * 1e-3]
        m.n_behavior_outputs = len(m.behavior_outputs)
        m.label_outputs = [0.2, 0.4, 0.5, -0.0]
        m.n_label_outputs = len(m.label_outputs)
    elif name == "label_batch_query_t":
        m.query_id = seq
        m.image_digests = [f"{i:08x}{k:024x}" for k in range(1 + i % 3)]
        m.n_images = len(m.image_digests)
    elif name == "label_batch_answer_t":
        m.query_id = seq
        m.answers = [sample_message(msgs.label_answer_t, i + k, seq_start=seq_start)
                     for k in range(1 + i % 3)]
        for answer in m.answers:
            answer.query_id = seq
        m.n_answers = len(m.answers)
    elif name == "label_query_t":
        m.query_id = seq
        m.frame = _frame(i, 64, 48)
        m.frame.frame_seq = -1
    elif name == "label_t":
        m.seq, m.word, m.frame_seq, m.trial_id = seq, _WORDS[i % 4], 3 * i, -1
    elif name == "learner_status_t":
        m.seq, m.n_modules, m.selected_module = seq, 3, i % 3
        m.reliability = [0.9, 0.05, 1.0 / 3.0]
        m.action_value_error = [0.01 * i, 1.5, 2.25]
        m.labels = list(_WORDS[: 1 + i % 4])
        m.n_labels = len(m.labels)
        m.hebbian_rows, m.hebbian_cols = 3, m.n_labels
        m.hebbian_weights = [0.125 * k for k in range(3 * m.n_labels)]
        m.n_hebbian = len(m.hebbian_weights)
        m.trials_done, m.labels_given, m.last_label_seq, m.last_trial_id = 5 * i, i, i - 1, 6
        m.phase, m.state = "behavior", "in_trial"
    elif name == "trial_event_t":
        m.seq, m.control_seq, m.event = seq, seq - 1, msgs.trial_event_t.END
        m.trial_id, m.trial_index, m.object_name, m.phase = 7, i, "ball", "behavior"
        m.reason, m.kicks, m.steps = msgs.trial_event_t.REASON_KICKS_DONE, 5, 12
        m.first_frame_seq, m.last_frame_seq, m.detail = 3 * i, 3 * i + 12, ""
    elif name == "world_control_t":
        m.seq, m.command, m.trial_id, m.trial_index = seq, msgs.world_control_t.START_TRIAL, 7, i
        m.object_name, m.phase, m.max_kicks, m.max_steps = "toy car", "behavior", 5, 0
    else:
        raise KeyError(f"no sample for message type {name!r}")
    return m


def channel_types() -> dict[str, type]:
    """Protocol channel name -> message type (from :data:`lexlcm.bus.node.CHANNEL_TYPES`)."""
    from lexlcm.bus.node import CHANNEL_TYPES

    return dict(CHANNEL_TYPES)


def publish_paced(publish: Callable[[str, bytes], None], rates: Mapping[str, float],
                  duration_s: float, *, prefix: str = "", seq_start: int = 0,
                  clock: Callable[[], float] = time.monotonic,
                  sleep: Callable[[float], None] = time.sleep) -> dict[str, Any]:
    """Publish sample messages on each channel of ``rates`` at its rate for ``duration_s``.

    Message ``k`` of a channel at rate ``r`` is due at ``start + k / r`` (an
    absolute schedule, so the mean rate does not drift with publishing time);
    each channel sends ``round(duration_s * r)`` messages.

    Args:
        publish: ``publish(channel, payload)``, e.g. ``lc.publish``.
        rates: channel name (protocol names, see :func:`channel_types`) -> Hz.
        duration_s: length of the burst, seconds.
        prefix: prepended to every channel name.
        seq_start: sequence field of each channel's first message.
        clock, sleep: injected by tests.

    Returns:
        The summary described in the module docstring.
    """
    types = channel_types()
    unknown = sorted(set(rates) - set(types))
    if unknown:
        raise ValueError(f"unknown channels {unknown}; known: {sorted(types)}")
    counts = {ch: int(round(duration_s * hz)) for ch, hz in rates.items() if hz > 0}
    start = clock()
    due = [(start, ch, 0) for ch, n in counts.items() if n > 0]
    heapq.heapify(due)
    sent = {prefix + ch: 0 for ch in counts}
    first: dict[str, int] = {}
    last: dict[str, int] = {}
    while due:
        t, ch, k = heapq.heappop(due)
        wait = t - clock()
        if wait > 0:
            sleep(wait)
        payload = sample_message(types[ch], k, seq_start=seq_start).encode()
        full = prefix + ch
        publish(full, payload)
        now_utime = time.time_ns() // 1000
        first.setdefault(full, now_utime)
        last[full] = now_utime
        sent[full] += 1
        if k + 1 < counts[ch]:
            heapq.heappush(due, (start + (k + 1) / rates[ch], ch, k + 1))
    return {"sent": sent, "types": {prefix + ch: types[ch].__name__ for ch in counts},
            "rates": {prefix + ch: rates[ch] for ch in counts},
            "first_utime": first, "last_utime": last}


def _parse_rates(text: str | None) -> dict[str, float]:
    if not text:
        return dict(DEFAULT_RATES)
    rates = {}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        if not sep:
            raise argparse.ArgumentTypeError(f"expected CHANNEL=HZ, got {item!r}")
        rates[name.strip()] = float(value)
    return rates


def main(argv: list[str] | None = None) -> int:
    """``python -m lexlcm.tools.traffic``: publish sample traffic, print the summary."""
    from lexlcm.bus.transport import open_lcm, resolve_url

    parser = argparse.ArgumentParser(prog="python -m lexlcm.tools.traffic",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--url", default=None, help="LCM URL (default: $LCM_DEFAULT_URL or udpm ttl=0)")
    parser.add_argument("--duration", type=float, default=5.0, help="seconds to publish")
    parser.add_argument("--rates", default=None, metavar="CH=HZ,..",
                        help="channels and rates (default: every protocol channel)")
    parser.add_argument("--prefix", default="", help="channel prefix")
    parser.add_argument("--seq-start", type=int, default=0, help="first sequence number")
    parser.add_argument("--wait-go", action="store_true",
                        help="print 'ready' on stdout and wait for a line on stdin before "
                             "publishing (lets a test start its receiver first)")
    args = parser.parse_args(argv)
    rates = _parse_rates(args.rates)
    types = channel_types()
    unknown = sorted(set(rates) - set(types))
    if unknown:
        parser.error(f"unknown channels {unknown}; known: {sorted(types)}")
    lc = open_lcm(resolve_url(args.url))
    for ch in rates:  # encode one of each first: the first camera frame pays numpy's warm-up
        sample_message(types[ch], 0).encode()
    if args.wait_go:
        print("ready", flush=True)
        sys.stdin.readline()
    summary = publish_paced(lc.publish, rates, args.duration, prefix=args.prefix,
                            seq_start=args.seq_start)
    print(json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
