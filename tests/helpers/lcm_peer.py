#!/usr/bin/env python3
"""A minimal world-like LCM peer for the node contract tests.

Used two ways: imported in-process (``PeerWorld`` over a shared ``memq://``
instance) and run as a child process over real ``udpm://``, so that both
transports run the same logic.

Child usage::

    lcm_peer.py serve  --url URL --prefix P [--drop-first-reply] [--heartbeat-period S]
    lcm_peer.py frames --url URL --prefix P --count N --pace-ms MS

``serve`` answers ACTION with CAMERA + STEP_RESULT and LABEL_QUERY with
LABEL_ANSWER, prints ``ready``, then obeys stdin lines ``burst N`` (publish N
LABEL messages with seq 1..N, then print ``burst_done N``), ``summary`` (print
``json {...}``) and ``quit``; SIGINT/SIGTERM or end of stdin stop it too. On
the way out it prints ``json {...}`` and ``closed <n active subscriptions>``.

``frames`` prints ``ready``, waits for ``go``, publishes N 320x240 rgb8 frames
with deterministic pixels (:func:`frame_pixels`), prints ``sent N``, and exits
at ``quit`` or end of stdin.
"""

from __future__ import annotations

import argparse
import json
import queue
import sys
import threading
import time

import numpy as np

from lexlcm.bus.node import (
    ACTION,
    CAMERA,
    LABEL,
    LABEL_ANSWER,
    LABEL_QUERY,
    STEP_RESULT,
    Node,
    Replier,
)
from lexlcm.bus.transport import decode_exact
from lexlcm.msgs import (
    action_t,
    camera_frame_t,
    label_answer_t,
    label_query_t,
    label_t,
    step_result_t,
)

WIDTH, HEIGHT = 320, 240


def frame_pixels(frame_seq: int, width: int = WIDTH, height: int = HEIGHT) -> bytes:
    """Deterministic rgb8 pixels that differ from frame to frame."""
    n = width * height * 3
    return ((np.arange(n, dtype=np.int64) * 7 + frame_seq * 13) % 251).astype(np.uint8).tobytes()


def make_frame(frame_seq: int, trial_id: int = -1) -> camera_frame_t:
    frame = camera_frame_t()
    frame.frame_seq = frame_seq
    frame.camera_utime = frame_seq * 33_333
    frame.width, frame.height, frame.stride = WIDTH, HEIGHT, WIDTH * 3
    frame.encoding = "rgb8"
    frame.trial_id = trial_id
    frame.data = frame_pixels(frame_seq)
    frame.size = len(frame.data)
    return frame


def drop_first_reply_wrapper(reply_channel_full: str):
    """A publish wrapper that loses the first STEP_RESULT for each seq (a lost reply)."""
    seen: set[int] = set()
    dropped: list[int] = []

    def wrap(inner):
        def publish(channel: str, data: bytes) -> None:
            if channel == reply_channel_full:
                seq = decode_exact(step_result_t, data).seq
                if seq not in seen:
                    seen.add(seq)
                    dropped.append(seq)
                    return
            inner(channel, data)
        return publish

    return wrap, dropped


class PeerWorld:
    """Answers requests like a (very) simple world.

    STEP_RESULT.reward is the number of actions performed so far, so a test can
    tell from the replies alone whether an action was performed twice.
    """

    def __init__(self, node: Node):
        self.node = node
        self.acted = 0
        self.seqs_acted: list[int] = []
        self.frame_seq = -1
        self.replier = Replier(node, ACTION, action_t, STEP_RESULT, self.on_action)
        self.query_replier = Replier(node, LABEL_QUERY, label_query_t, LABEL_ANSWER,
                                     self.on_query, seq_field="query_id",
                                     reply_seq_field="query_id")

    def on_action(self, action: action_t):
        self.acted += 1
        self.seqs_acted.append(action.seq)
        self.frame_seq += 1
        frame = make_frame(self.frame_seq, action.trial_id)
        result = step_result_t()
        result.trial_id = action.trial_id
        result.action = action.action
        result.status = step_result_t.STATUS_OK
        result.reward = float(self.acted)
        result.displacement_m = 0.01 * self.acted
        result.kicks_in_trial = self.acted
        result.steps_in_trial = self.acted
        result.frame_seq = self.frame_seq
        return [(CAMERA, frame), (STEP_RESULT, result)]

    def on_query(self, query: label_query_t) -> label_answer_t:
        answer = label_answer_t()
        answer.word = f"sum{sum(query.frame.data)}"  # proves the nested image arrived intact
        answer.path = label_answer_t.PATH_LABEL
        answer.object_found = True
        answer.behavior = -1
        answer.label = query.frame.width
        answer.label_output = float(query.frame.height)
        answer.n_label_outputs = 2
        answer.label_outputs = [0.25, 0.75]
        return answer

    def burst(self, count: int) -> None:
        for seq in range(1, count + 1):
            label = label_t()
            label.seq = seq
            label.word = f"w{seq}"
            label.frame_seq = seq
            label.trial_id = -1
            self.node.publish(LABEL, label)

    def summary(self) -> dict:
        return {
            "acted": self.acted,
            "seqs_acted": self.seqs_acted,
            "replier": dict(self.replier.stats),
            "query_replier": dict(self.query_replier.stats),
            "counters": {ch: c.as_dict() for ch, c in self.node.counters.items()},
        }


def _stdin_lines() -> queue.Queue:
    lines: queue.Queue = queue.Queue()

    def pump() -> None:
        for line in sys.stdin:
            lines.put(line.strip())
        lines.put(None)

    threading.Thread(target=pump, daemon=True).start()
    return lines


def serve(args: argparse.Namespace) -> int:
    wrapper, dropped = (None, [])
    if args.drop_first_reply:
        wrapper, dropped = drop_first_reply_wrapper(args.prefix + STEP_RESULT)
    node = Node("lcm_peer", url=args.url, prefix=args.prefix,
                heartbeat_period_s=args.heartbeat_period, publish_wrapper=wrapper)
    node.install_signal_handlers()
    world = PeerWorld(node)
    commands = _stdin_lines()
    print("ready", flush=True)
    while not node.stop_requested:
        node.spin_once(0.02)
        try:
            command = commands.get_nowait()
        except queue.Empty:
            continue
        if command is None or command == "quit":
            node.stop()
        elif command.startswith("burst "):
            count = int(command.split()[1])
            world.burst(count)
            print(f"burst_done {count}", flush=True)
        elif command == "summary":
            print("json " + json.dumps(dict(world.summary(), dropped_replies=dropped)), flush=True)
    print("json " + json.dumps(dict(world.summary(), dropped_replies=dropped)), flush=True)
    node.close()
    print(f"closed {sum(sub.active for sub in (world.replier.subscription, world.query_replier.subscription))}",
          flush=True)
    return 0


def frames(args: argparse.Namespace) -> int:
    node = Node("lcm_peer_frames", url=args.url, prefix=args.prefix, heartbeat_period_s=None)
    commands = _stdin_lines()
    prepared = [make_frame(seq) for seq in range(args.count)]  # encode cost off the clock
    print("ready", flush=True)
    command = commands.get()
    if command == "go":
        for frame in prepared:
            node.publish(CAMERA, frame)
            time.sleep(args.pace_ms / 1000.0)  # pacing, so the receiver's buffer keeps up
        print(f"sent {len(prepared)}", flush=True)
        while command not in (None, "quit"):
            command = commands.get()
    node.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="mode", required=True)
    p_serve = sub.add_parser("serve")
    p_frames = sub.add_parser("frames")
    for p in (p_serve, p_frames):
        p.add_argument("--url", required=True)
        p.add_argument("--prefix", required=True)
    p_serve.add_argument("--drop-first-reply", action="store_true")
    p_serve.add_argument("--heartbeat-period", type=float, default=0.2)
    p_frames.add_argument("--count", type=int, default=100)
    p_frames.add_argument("--pace-ms", type=float, default=3.0)
    args = parser.parse_args(argv)
    return serve(args) if args.mode == "serve" else frames(args)


if __name__ == "__main__":
    sys.exit(main())
