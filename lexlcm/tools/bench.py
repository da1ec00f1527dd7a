"""``lexlcm bench WHAT``: run one of the benchmarks in ``tools/`` and print its figures.

The benchmarks live in the source checkout's ``tools/`` folder (they are scripts,
not part of the installed package); this finds them next to the package.
"""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

from lexlcm.errors import LexlcmError

SCRIPTS = {"core": "bench_core.py", "world": "bench_world.py", "lcm": "bench_lcm.py",
           "spy": "bench_spy.py", "run": "bench_run.py"}


def tools_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "tools"


def main(args) -> int:
    script = tools_dir() / SCRIPTS[args.what]
    if not script.exists():
        raise LexlcmError(f"{script}: benchmark not found (benchmarks run from a source "
                          "checkout: pip install -e .)")
    sys.argv = [str(script), *args.rest]
    try:
        runpy.run_path(str(script), run_name="__main__")
    except SystemExit as e:
        return int(e.code or 0)
    return 0
