#!/usr/bin/env python3
"""Benchmark of the whole experiment: wall time of a run and of each phase, median of N.

Runs ``lexlcm run`` (three processes over LCM, headless PyBullet) ``--repeats``
times into temporary directories and prints, per run and as the median, the total
wall time and the time of each phase, read from the caregiver's timestamped log:
start-up (the test images, the processes starting and finding each other), phase 1
behaviour learning, phase 2 label teaching, phase 3 new objects with the
evaluations, and the end (stopping the processes, the plots).

The test images are cached per machine (``lexlcm.experiment.testimages``); the
benchmark uses a cache of its own that starts empty. Its first run of this checkout
renders them into it, as a machine's first run does: it is printed, and left out of
the median, which is that of the runs after it, as every run after a machine's
first is.

``--baseline REV`` also runs a git revision of this checkout (in a temporary
worktree, with this environment's libraries) and alternates the two, so that both
are measured side by side under the same conditions; it prints the ratio of the
medians.

    python tools/bench_run.py [CONFIG] [--seed N] [--set KEY=VALUE ...] [--repeats 3]
                              [--baseline 892088a]
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
STAMP = re.compile(r"^(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) caregiver INFO (.*)$")
PHASES = ("start-up", "phase 1", "phase 2", "phase 3", "end")


def phase_times(log: Path, started: dt.datetime, total: float) -> dict[str, float]:
    """Seconds spent in each of :data:`PHASES`, from the caregiver's log."""
    marks: dict[str, dt.datetime] = {}
    for line in log.read_text().splitlines():
        m = STAMP.match(line)
        if not m:
            continue
        for key in ("phase 1", "phase 2", "phase 3", "done"):
            if m.group(2).startswith(key) and key not in marks:
                marks[key] = dt.datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f")
    if set(marks) != {"phase 1", "phase 2", "phase 3", "done"}:
        raise SystemExit(f"bench_run: {log} does not show every phase: {sorted(marks)}")
    at = {k: (v - started).total_seconds() for k, v in marks.items()}
    return {"start-up": at["phase 1"], "phase 1": at["phase 2"] - at["phase 1"],
            "phase 2": at["phase 3"] - at["phase 2"], "phase 3": at["done"] - at["phase 3"],
            "end": total - at["done"]}


def baseline_python(tree: Path, tmp: Path) -> str:
    """A Python that imports lexlcm from ``tree`` and everything else from this one.

    A bare venv whose one ``.pth`` puts the worktree first and this environment's
    site-packages after it (paths added by a ``.pth`` are not scanned for ``.pth``
    files, so this environment's editable install of lexlcm stays out).
    """
    venv = tmp / "baseline-venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                          check=True, capture_output=True, text=True).stdout.strip()
    ours = [p for p in sys.path if p.endswith("site-packages")]
    Path(site, "lexlcm_baseline.pth").write_text("\n".join([str(tree), *ours]) + "\n")
    return str(python)


def one_run(python: str, cmd_args: list[str], env: dict[str, str], out: Path) -> dict[str, float]:
    cmd = [python, "-m", "lexlcm", "run", *cmd_args, "--out", str(out), "--quiet"]
    started = dt.datetime.now()
    t0 = time.monotonic()
    # from a directory of its own: ``python -m`` puts the working directory first on
    # sys.path, and a checkout's lexlcm/ there would shadow the revision being run
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=out.parent)
    total = time.monotonic() - t0
    if proc.returncode != 0:
        raise SystemExit(f"bench_run: {' '.join(cmd)} failed:\n{proc.stdout}{proc.stderr}")
    return {"total": total, **phase_times(out / "caregiver.log", started, total)}


def show(name: str, times: dict[str, float]) -> str:
    phases = "  ".join(f"{k} {times[k]:5.1f}" for k in PHASES)
    return f"  {name:22s} {times['total']:6.1f} s   ({phases})"


def median_of(runs: list[dict[str, float]]) -> dict[str, float]:
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("config", nargs="?", default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--repeats", type=int, default=3, help="runs of each (default 3)")
    parser.add_argument("--baseline", metavar="REV", default=None,
                        help="also run this git revision, alternating with this checkout")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    config = args.config
    if config and Path(config).exists():
        config = str(Path(config).resolve())
    cmd_args = ([config] if config else []) + ["--seed", str(args.seed)]
    for o in args.overrides:
        cmd_args += ["--set", o]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        env = dict(os.environ, LEXLCM_CACHE_DIR=str(tmp / "cache"))
        variants = {"this checkout": sys.executable}
        if args.baseline:
            tree = tmp / "baseline"
            subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "--quiet",
                            str(tree), args.baseline], check=True)
            variants[args.baseline] = baseline_python(tree, tmp)
        try:
            print(f"lexlcm run {' '.join(cmd_args)}: {args.repeats} runs each, wall seconds "
                  f"(phases: {', '.join(PHASES)})", flush=True)
            first = one_run(sys.executable, cmd_args, env, tmp / "first")
            print(show("this checkout, first", first)
                  + " renders the test images into the empty cache; not in the median",
                  flush=True)
            runs: dict[str, list[dict[str, float]]] = {name: [] for name in variants}
            for i in range(args.repeats):
                for k, (name, python) in enumerate(variants.items()):
                    times = one_run(python, cmd_args, env, tmp / f"run-{k}-{i}")
                    runs[name].append(times)
                    print(show(f"{name} #{i + 1}", times), flush=True)
            print("median")
            medians = {name: median_of(r) for name, r in runs.items()}
            for name, m in medians.items():
                print(show(name, m))
            if args.baseline:
                ratio = medians["this checkout"]["total"] / medians[args.baseline]["total"]
                print(f"this checkout takes {ratio:.2f} of {args.baseline}'s wall time "
                      f"({1 / ratio:.2f}x faster)")
        finally:
            if args.baseline:
                subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force",
                                str(tmp / "baseline")], check=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
