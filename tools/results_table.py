#!/usr/bin/env python3
"""Print a Markdown table of results directories written by ``lexlcm run``.

    python tools/results_table.py results/default-seed*  [--label NAME]

One row per directory (seed): modules at the end of phase 1, the lowest
module_consistency over the training objects, hebbian_bijection, mean labelling
success before phase 3 and after 12 and 20 phase-3 trials, trials_to_80, wall time;
then the mean over the rows.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def row(summary: dict) -> dict:
    success = {e["trial"]: e["mean"] for e in summary["success"]}
    consistency = [v for v in summary["module_consistency"].values() if v is not None]
    return {"seed": summary["seed"], "modules": summary["modules"],
            "min_consistency": min(consistency) if consistency else None,
            "bijection": summary["hebbian_bijection"], "before": success.get(0),
            "at_12": success.get(12), "at_20": success.get(20),
            "trials_to_80": summary["trials_to_80"], "wall_s": summary.get("wall_seconds")}


def fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.2f}"
    return str(value)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dirs", nargs="+", type=Path)
    parser.add_argument("--label", default="")
    args = parser.parse_args(argv)
    rows = [row(json.loads((d / "summary.json").read_text())) for d in args.dirs]
    cols = list(rows[0])
    print(f"| {args.label or 'config'} | " + " | ".join(cols) + " |")
    print("|" + " --- |" * (len(cols) + 1))
    for r in rows:
        print(f"| | " + " | ".join(fmt(r[c]) for c in cols) + " |")
    means = {}
    for c in ("modules", "min_consistency", "before", "at_12", "at_20", "wall_s"):
        values = [r[c] for r in rows if isinstance(r[c], (int, float)) and r[c] is not None]
        means[c] = sum(values) / len(values) if values else None
    print("| **mean** | " + " | ".join(fmt(means.get(c)) if c in means else
                                      (f"{sum(1 for r in rows if r[c])}/{len(rows)}"
                                       if c == "bijection" else "")
                                      for c in cols) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
