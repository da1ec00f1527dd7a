"""tools/bench_spy.py runs and accounts for every message it feeds (figures are printed, not judged)."""

from __future__ import annotations

import re
import subprocess

from toolhelpers import PYTHON, REPO


def test_bench_spy_prints_a_rate_for_every_path():
    proc = subprocess.run([PYTHON, str(REPO / "tools" / "bench_spy.py"), "--messages", "300"],
                          capture_output=True, text=True, timeout=300, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    rates = dict(re.findall(r"^\s+(\w+) .*?([\d,]+) msg/s", proc.stdout, re.MULTILINE))
    assert sorted(rates) == ["decode", "handler", "log", "memq"]
    accounted = re.search(r"\((\d+) of (\d+) accounted\)", proc.stdout)
    assert accounted and accounted.group(1) == accounted.group(2)
