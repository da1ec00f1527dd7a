#!/usr/bin/env python3
"""Benchmark of the transport: request/reply round trips, raw lcm beside the node layer.

Starts an echo process and measures, in the same run and over the same bus
(``udpm`` with ``ttl=0`` on a port of its own), the round trip of a LABEL_QUERY
answered by a LABEL_ANSWER, two ways:

* **raw lcm**: the generated classes' ``encode``/``decode`` and ``LCM.publish`` /
  ``handle_timeout``, nothing else;
* **node layer**: :class:`~lexlcm.bus.node.Requester` and
  :class:`~lexlcm.bus.node.Replier` on :class:`~lexlcm.bus.node.Node` (strict
  decoding, per-channel counters, seq matching, the replier's answer cache), as
  the learner and caregiver use them.

Payloads: a query with a 4x4 frame (about 100 bytes) and one with a 320x240 RGB
frame (230 400 bytes, a camera frame). Prints the median and the 99th percentile
per case; nothing is asserted.

    python tools/bench_lcm.py [--n 500] [--port 7669]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

import lcm
import numpy as np

from lexlcm.bus import conversions as conv
from lexlcm.bus.node import Node, Replier, Requester
from lexlcm.msgs import label_answer_t, label_query_t

SIZES = {"4x4 frame": (4, 4), "320x240 frame": (240, 320)}


def url_of(port: int) -> str:
    return f"udpm://239.255.76.67:{port}?ttl=0&recv_buf_size=2097152"


def query(shape: tuple[int, int]) -> label_query_t:
    rgb = np.random.default_rng(0).integers(0, 256, (*shape, 3), dtype=np.uint8)
    return conv.query_to_msg(rgb, 0)


def answer(query_id: int) -> label_answer_t:
    msg = label_answer_t()
    msg.query_id = query_id
    msg.word, msg.behavior, msg.label = "ball", 0, 0
    return msg


def serve(mode: str, url: str, prefix: str) -> None:
    """The echo side: answer every PING with a PONG until killed."""
    if mode == "raw":
        lc = lcm.LCM(url)

        def on_ping(channel: str, data: bytes) -> None:
            q = label_query_t.decode(data)
            lc.publish(prefix + "PONG", answer(q.query_id).encode())

        lc.subscribe(prefix + "PING", on_ping).set_queue_capacity(1000)
        while True:
            lc.handle_timeout(1000)
    node = Node("bench_echo", url=url, prefix=prefix, heartbeat_period_s=None)
    Replier(node, "PING", label_query_t, "PONG", lambda q: answer(q.query_id),
            seq_field="query_id", reply_seq_field="query_id")
    node.spin()


def raw_round_trips(url: str, prefix: str, msg: label_query_t, n: int) -> list[float]:
    lc = lcm.LCM(url)
    replies: set[int] = set()
    lc.subscribe(prefix + "PONG", lambda c, d: replies.add(label_answer_t.decode(d).query_id))
    deadline = time.monotonic() + 20.0
    times = []
    for i in range(n + 10):
        msg.query_id = i
        t0 = time.perf_counter()
        lc.publish(prefix + "PING", msg.encode())
        while i not in replies:
            if lc.handle_timeout(200) == 0:  # lost (the echo process was still starting)
                if time.monotonic() > deadline:
                    raise SystemExit("bench_lcm: the raw echo process does not answer")
                lc.publish(prefix + "PING", msg.encode())
        if i >= 10:  # the first ones wait for the echo process to subscribe
            times.append(time.perf_counter() - t0)
    return times


def node_round_trips(url: str, prefix: str, msg: label_query_t, n: int) -> list[float]:
    node = Node("bench_client", url=url, prefix=prefix, heartbeat_period_s=None)
    requester = Requester(node, "PING", "PONG", label_answer_t, timeout_s=0.2, retries=100,
                          seq_field="query_id", reply_seq_field="query_id")
    for _ in range(10):  # the echo process subscribes; retries cover its start
        requester.request(msg)
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        requester.request(msg, retries=0, timeout_s=2.0)
        times.append(time.perf_counter() - t0)
    node.close()
    return times


def summary(times: list[float]) -> str:
    ordered = sorted(times)
    p99 = ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]
    return f"median {1e6 * statistics.median(ordered):8.0f} us   p99 {1e6 * p99:8.0f} us"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=500, help="round trips per case")
    parser.add_argument("--port", type=int, default=7669, help="multicast port of the bench")
    parser.add_argument("--serve", choices=["raw", "node"], help=argparse.SUPPRESS)
    parser.add_argument("--prefix", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    url = url_of(args.port)
    if args.serve:
        serve(args.serve, url, args.prefix)
        return 0
    print(f"LABEL_QUERY -> LABEL_ANSWER round trips between two processes on {url}, "
          f"{args.n} each")
    for mode, run in (("raw lcm", raw_round_trips), ("node layer", node_round_trips)):
        prefix = f"bench{os.getpid()}{mode[0]}/"
        echo = subprocess.Popen([sys.executable, __file__, "--serve", mode.split()[0],
                                 "--port", str(args.port), "--prefix", prefix])
        try:
            for label, shape in SIZES.items():
                msg = query(shape)
                size = len(msg.encode())
                print(f"  {mode:10s} {label:14s} ({size:7d} B): "
                      f"{summary(run(url, prefix, msg, args.n))}", flush=True)
        finally:
            echo.kill()
            echo.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main())
