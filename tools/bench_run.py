#!/usr/bin/env python3
"""Benchmark of the whole experiment: wall time of a default run and of each phase.

Runs ``lexlcm run`` (three processes over LCM, headless PyBullet) into a temporary
directory and prints the total wall time and the time of each phase, read from the
caregiver's timestamped log (phase 1 behaviour learning, phase 2 label teaching,
phase 3 new objects with the evaluations), plus the test-image rendering before.

    python tools/bench_run.py [CONFIG] [--seed N] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import datetime as dt
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STAMP = re.compile(r"^(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) caregiver INFO (.*)$")


def phase_times(log: Path) -> dict[str, float]:
    """First time each phase was announced, and 'done', in seconds from the log's start."""
    marks: dict[str, dt.datetime] = {}
    first = None
    for line in log.read_text().splitlines():
        m = STAMP.match(line)
        if not m:
            continue
        t = dt.datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f")
        first = first or t
        text = m.group(2)
        for key in ("phase 1", "phase 2", "phase 3", "done"):
            if text.startswith(key) and key not in marks:
                marks[key] = t
    return {k: (v - first).total_seconds() for k, v in marks.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("config", nargs="?", default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "lexlcm", "run", *( [args.config] if args.config else []),
               "--out", str(out), "--quiet", "--seed", str(args.seed)]
        for o in args.overrides:
            cmd += ["--set", o]
        t0 = time.monotonic()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        total = time.monotonic() - t0
        if proc.returncode != 0:
            print(proc.stdout + proc.stderr, file=sys.stderr)
            return proc.returncode
        marks = phase_times(out / "caregiver.log")
    print(f"full run (lexlcm run, seed {args.seed}; test images, three processes, plots): "
          f"{total:7.1f} s wall")
    spans = [("caregiver start-up (peers answer)", None, "phase 1"), ("phase 1 behaviour learning",
             "phase 1", "phase 2"), ("phase 2 label teaching", "phase 2", "phase 3"),
             ("phase 3 new objects + evaluations", "phase 3", "done")]
    for name, a, b in spans:
        if b in marks and (a is None or a in marks):
            start = 0.0 if a is None else marks[a]
            print(f"  {name:36s} {marks[b] - start:7.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
