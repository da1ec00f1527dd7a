#!/usr/bin/env python3
"""How many messages per second ``lexlcm spy`` can account for; prints figures, asserts nothing.

The traffic is the mix of :data:`lexlcm.tools.traffic.DEFAULT_RATES` (30 Hz
320x240 camera, lockstep at 20 Hz, the rest at 5-10 Hz: 110 messages and about
7 MB per second of real time), fed at full speed through four paths:

* ``handler``: :meth:`Spy.account` on payloads already in memory - the work
  done inside LCM's handler, i.e. what decides whether LCM's queue overflows;
* ``memq``: published on ``memq://`` and received through a
  :class:`~lexlcm.bus.node.Node` raw subscription into the spy (publish + handle +
  account), in batches that fit the subscription's queue;
* ``checks``: the deferred decode checks (:meth:`Spy.check_pending`);
* ``log``: ``spy --log`` on a log file (read with ``lcm.EventLog``, account,
  check), the path of ``lexlcm spy --log``.

Usage::

    python tools/bench_spy.py                       # 20 000 messages of the default mix
    python tools/bench_spy.py --messages 5000 --log run.lcmlog
"""

from __future__ import annotations

import argparse
import itertools
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))  # run as a script from a checkout

from lexlcm.tools.spy import Spy, run_log  # noqa: E402
from lexlcm.tools.traffic import DEFAULT_RATES, channel_types, sample_message  # noqa: E402


def traffic_mix(n_messages: int) -> list[tuple[str, bytes]]:
    """``n_messages`` payloads interleaved in proportion to the default rates."""
    types = channel_types()
    total_rate = sum(DEFAULT_RATES.values())
    # A few distinct payloads per channel, reused: the point is the spy, not encoding.
    per_channel = {ch: [sample_message(types[ch], i).encode() for i in range(4)]
                   for ch in DEFAULT_RATES}
    schedule = sorted((k / hz, ch) for ch, hz in DEFAULT_RATES.items()
                      for k in range(int(round(n_messages * hz / total_rate))))
    cycle = {ch: itertools.cycle(p) for ch, p in per_channel.items()}
    return [(ch, next(cycle[ch])) for _, ch in schedule[:n_messages]]


def bench_handler(mix: list[tuple[str, bytes]]) -> float:
    spy = Spy(check=False)
    start = time.perf_counter()
    for i, (channel, data) in enumerate(mix):
        spy.account(channel, data, i * 1e-3)
    return len(mix) / (time.perf_counter() - start)


def bench_checks(mix: list[tuple[str, bytes]]) -> float:
    spy = Spy(check=True)
    for i, (channel, data) in enumerate(mix[:5000]):  # the backlog holds at most 10 000
        spy.account(channel, data, i * 1e-3)
    start = time.perf_counter()
    done = spy.check_pending(None)
    return done / (time.perf_counter() - start)


def bench_memq(mix: list[tuple[str, bytes]]) -> tuple[float, int]:
    import lcm

    from lexlcm.bus.node import Node

    lc = lcm.LCM("memq://")
    node = Node("bench_spy", lc=lc, heartbeat_period_s=None)
    spy = Spy(check=False)
    node.subscribe_raw(".*", lambda ch, data: spy.account(ch, data, time.monotonic()),
                       queue="deep")
    batch = 5000  # below the deep queue's 10 000 so that LCM drops nothing
    start = time.perf_counter()
    for i in range(0, len(mix), batch):
        for channel, data in mix[i:i + batch]:
            lc.publish(channel, data)
        while node.spin_once(0.0):
            pass
    elapsed = time.perf_counter() - start
    node.close()
    accounted = sum(s.count for s in spy.channels.values())
    return accounted / elapsed, accounted


def write_log(path: Path, mix: list[tuple[str, bytes]]) -> None:
    import lcm

    log = lcm.EventLog(str(path), "w", overwrite=True)
    for i, (channel, data) in enumerate(mix):
        log.write_event(1_700_000_000_000_000 + i * 9091, channel, data)  # ~110 msg/s
    log.close()


def bench_log(path: Path) -> tuple[float, float, int]:
    spy = Spy(check=True)
    counted = {"bytes": 0}

    def account(channel: str, data: bytes, t: float) -> None:
        counted["bytes"] += len(data)
        spy.account(channel, data, t)

    def check_batch() -> None:
        if spy.pending >= 1000:
            spy.check_pending(None)

    start = time.perf_counter()
    run_log(str(path), account, after_event=check_batch)
    spy.check_pending(None)
    elapsed = time.perf_counter() - start
    n = sum(s.count for s in spy.channels.values())
    return n / elapsed, counted["bytes"] / elapsed / 1e6, n


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--messages", type=int, default=20_000, help="messages per path")
    parser.add_argument("--log", type=Path, default=None,
                        help="log file for the 'log' path (default: one written from the mix)")
    args = parser.parse_args(argv)
    mix = traffic_mix(args.messages)
    need = sum(DEFAULT_RATES.values())
    mb = sum(len(d) for _, d in mix) / 1e6
    print(f"bench_spy: {len(mix)} messages, {mb:.1f} MB, mix of {len(DEFAULT_RATES)} channels "
          f"(live traffic: {need:.0f} msg/s)")
    rate = bench_handler(mix)
    print(f"  handler (account only)      {rate:12,.0f} msg/s  ({rate / need:,.0f}x live)")
    rate, accounted = bench_memq(mix)
    print(f"  memq (publish+handle+count) {rate:12,.0f} msg/s  ({accounted} of {len(mix)} "
          f"accounted)")
    rate = bench_checks(mix)
    print(f"  decode checks               {rate:12,.0f} msg/s")
    with tempfile.TemporaryDirectory(prefix="lexlcm_bench_spy_") as tmp:
        log_path = args.log
        if log_path is None:
            log_path = Path(tmp) / "mix.lcmlog"
            write_log(log_path, mix)
        rate, mbps, n = bench_log(log_path)
    print(f"  log (read+count+check)      {rate:12,.0f} msg/s  ({mbps:,.0f} MB/s, {n} messages "
          f"of {log_path.name})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
