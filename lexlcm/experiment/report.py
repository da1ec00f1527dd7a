"""``lexlcm report``: the criteria and success figures of many runs, grouped.

A run is a directory written by ``lexlcm run`` (``summary.json``, ``config.yaml``,
``events.jsonl``); ``lexlcm report DIR...`` takes runs or directories holding
many (a sweep's output tree, searched recursively) and groups them by config and
object set:

- a run written by ``lexlcm sweep`` names both in ``sweep_run.json``
  (``{"config": ..., "objects": ..., "seed": N}``);
- otherwise the config is the shipped config whose resolved form the run's
  ``config.yaml`` equals, or ``unnamed-<8 hex>`` (a hash of ``config.yaml``
  without what differs between runs of one config: the seed, the channel prefix,
  the object set, the test-image file), and the object set is the stem of
  ``world.objects`` (``shipped`` for the shipped set).

For each group it counts the runs meeting each of the paper's criteria and all
four, gives mean and spread of the labelling success before phase 3 and at
phase-3 trials 12 and 20, overall and per new object, and lists the failing runs
with their lowest new object and how many of its trials went to its word's module.
The stages are pure functions, testable without files: :func:`run_row` (one
summary -> one row), :func:`aggregate` (rows -> groups), :func:`to_markdown` and
:func:`to_json`; :func:`load_runs` and :func:`write_report` touch the disk.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from lexlcm.errors import LexlcmError
from lexlcm.experiment.protocol import SUCCESS_TRIAL

#: every training object keeps its module on at least this share of its trials
CONSISTENCY_MIN = 0.9
#: mean labelling success of the new objects the paper reaches (section 3.5) at
#: phase-3 trial SUCCESS_TRIAL
SUCCESS_MIN = 0.8
#: the end of the paper's phase 3 (Fig. 13)
FINAL_TRIAL = 20
#: (trial, heading) of the success columns; trial 0 is the evaluation before phase 3
SUCCESS_POINTS = ((0, "before phase 3"), (SUCCESS_TRIAL, f"at trial {SUCCESS_TRIAL}"),
                  (FINAL_TRIAL, f"at trial {FINAL_TRIAL}"))
#: criterion -> (column heading, what it asks of a run)
CRITERIA = {
    "modules": ("modules", ("one module per training object (summary 'modules', the most "
                            "modules at any trial of phase 1, equals their number; the "
                            "paper's 4)")),
    "consistency": (f"consistency >= {CONSISTENCY_MIN}",
                    f"every training object's module_consistency >= {CONSISTENCY_MIN}"),
    "bijection": ("bijection", ("hebbian_bijection: each module's strongest word is its "
                                "object's label, one to one")),
    "success": (f"success at {SUCCESS_TRIAL} >= {SUCCESS_MIN}",
                (f"mean success of the new objects at phase-3 trial {SUCCESS_TRIAL} "
                 f">= {SUCCESS_MIN}")),
}
SHIPPED_OBJECTS = "shipped"
SWEEP_RUN_FILE = "sweep_run.json"
# config.yaml keys that differ between runs of one config (the object set is the
# other grouping key, so it is not part of the config's identity either).
_RUN_SPECIFIC_KEYS = (("seed",), ("lcm", "prefix"), ("world", "objects"),
                      ("experiment", "test_images_file"))


@dataclass(frozen=True)
class Run:
    """One finished run as found on disk.

    Attributes:
        directory: the run directory, as reached from the arguments.
        config: the name of its config.
        objects: the name of its object set.
        seed: its seed.
        summary: its ``summary.json``.
    """

    directory: str
    config: str
    objects: str
    seed: int
    summary: dict[str, Any]


# ---------------------------------------------------------------- finding and loading runs

def find_run_dirs(paths: Sequence[str | Path]) -> tuple[list[Path], list[Path]]:
    """Finished and unfinished run directories under ``paths``, each once, in order.

    A directory with ``summary.json`` is a finished run; one with ``config.yaml``
    and ``events.jsonl`` but no summary is a run still going (or killed). Neither
    is searched further (a run's own ``learner/`` holds no runs).

    Raises:
        LexlcmError: a path does not exist or holds no finished run.
    """
    finished: list[Path] = []
    unfinished: list[Path] = []
    seen: set[Path] = set()
    for path in map(Path, paths):
        if not path.is_dir():
            raise LexlcmError(f"{path}: no such directory")
        found = 0
        for root, dirs, files in os.walk(path):
            dirs.sort()
            here = Path(root)
            if "summary.json" in files or {"config.yaml", "events.jsonl"} <= set(files):
                dirs[:] = []
                found += "summary.json" in files
                key = here.resolve()
                if key in seen:
                    continue
                seen.add(key)
                (finished if "summary.json" in files else unfinished).append(here)
        if not found:
            raise LexlcmError(f"{path}: no run in it (no summary.json below it)")
    return finished, unfinished


def load_run(directory: str | Path) -> Run:
    """Read one run directory: its summary and the names of its config and object set.

    Raises:
        LexlcmError: ``summary.json``, ``sweep_run.json`` or ``config.yaml`` cannot be
            read or lacks what the report needs (the message names the file).
    """
    directory = Path(directory)
    summary_file = directory / "summary.json"
    summary = _read_json(summary_file)
    check_summary(summary, str(summary_file))
    sweep_file = directory / SWEEP_RUN_FILE
    if sweep_file.exists():
        tag = _read_json(sweep_file)
        for key, kind, what in (("config", str, "a name"), ("objects", str, "a name"),
                                ("seed", int, "an integer")):
            value = tag.get(key) if isinstance(tag, dict) else None
            if not isinstance(value, kind) or isinstance(value, bool):
                raise LexlcmError(f"{sweep_file}: {key}: expected {what}, got {value!r:.40}")
        return Run(str(directory), tag["config"], tag["objects"], tag["seed"], summary)
    config_file = directory / "config.yaml"
    try:
        config = yaml.safe_load(config_file.read_text())
    except OSError as e:
        raise LexlcmError(f"{config_file}: cannot read ({e.strerror}); without it or "
                          f"{SWEEP_RUN_FILE} the run's config is unknown") from e
    except yaml.YAMLError as e:
        raise LexlcmError(f"{config_file}: not YAML ({str(e).splitlines()[0]})") from e
    if not isinstance(config, dict):
        raise LexlcmError(f"{config_file}: expected a mapping")
    return Run(str(directory), config_name(config), object_set_name(config),
               int(summary["seed"]), summary)


def load_runs(paths: Sequence[str | Path]) -> tuple[list[Run], list[str]]:
    """Every finished run under ``paths``, and the unfinished run directories."""
    finished, unfinished = find_run_dirs(paths)
    return [load_run(d) for d in finished], [str(d) for d in unfinished]


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except OSError as e:
        raise LexlcmError(f"{path}: cannot read ({e.strerror})") from e
    except json.JSONDecodeError as e:
        raise LexlcmError(f"{path}: not JSON ({e.msg} at line {e.lineno})") from e


def check_summary(summary: Any, source: str) -> None:
    """Raise a LexlcmError naming ``source`` and the key if ``summary`` lacks what a row needs."""
    if not isinstance(summary, dict):
        raise LexlcmError(f"{source}: expected a JSON object")
    expected = {"seed": int, "modules": int, "module_consistency": dict,
                "hebbian_bijection": bool, "success": list}
    for key, kind in expected.items():
        if key not in summary:
            raise LexlcmError(f"{source}: {key}: missing")
        if not isinstance(summary[key], kind) or (kind is int and isinstance(summary[key], bool)):
            raise LexlcmError(f"{source}: {key}: expected {kind.__name__}, "
                              f"got {summary[key]!r:.40}")
    for i, point in enumerate(summary["success"]):
        if not (isinstance(point, dict) and isinstance(point.get("trial"), int)
                and isinstance(point.get("mean"), (int, float))
                and isinstance(point.get("per_object"), dict)):
            raise LexlcmError(f"{source}: success[{i}]: expected trial, mean and per_object")


# ---------------------------------------------------------------- names of configs and object sets

def config_identity(config: Mapping[str, Any]) -> str:
    """A hash of a resolved config without its run-specific keys (8 hex digits)."""
    data = json.loads(json.dumps(config))
    for path in _RUN_SPECIFIC_KEYS:
        parent = data
        for key in path[:-1]:
            parent = parent.get(key) if isinstance(parent, dict) else None
        if isinstance(parent, dict):
            parent.pop(path[-1], None)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:8]


def config_name(config: Mapping[str, Any]) -> str:
    """The shipped config ``config`` resolves to, else ``unnamed-<config_identity>``."""
    identity = config_identity(config)
    return _shipped_identities().get(identity, f"unnamed-{identity}")


_SHIPPED: dict[str, str] = {}


def _shipped_identities() -> dict[str, str]:
    """identity -> name of each shipped config (computed once)."""
    if not _SHIPPED:
        from lexlcm.config.loader import load_config, shipped_config_names

        for name in shipped_config_names():
            # Through YAML as a run's config.yaml is, so that both hash the same types.
            data = yaml.safe_load(load_config(name).to_yaml())
            _SHIPPED.setdefault(config_identity(data), name)
    return _SHIPPED


def object_set_name(config: Mapping[str, Any]) -> str:
    """The stem of ``world.objects``; ``shipped`` when it is unset or the shipped file."""
    path = (config.get("world") or {}).get("objects")
    if not path:
        return SHIPPED_OBJECTS
    from bullet_world.object_set import DEFAULT_OBJECTS_PATH

    if Path(path).resolve() == DEFAULT_OBJECTS_PATH:
        return SHIPPED_OBJECTS
    return Path(path).stem


# ---------------------------------------------------------------- rows and groups

def run_row(summary: Mapping[str, Any], *, config: str = "", objects: str = "",
            directory: str = "", seed: int | None = None) -> dict[str, Any]:
    """One run's criteria and success figures, from its ``summary.json``.

    ``seed`` overrides the summary's (a sweep names it in ``sweep_run.json``).

    ``lowest`` is the new object with the lowest success at trial ``SUCCESS_TRIAL``
    (at the last evaluation if the run has none at that trial), with how many of its
    trials before then went to its word's module (``identified`` of ``trials``; None
    when the summary does not say: ``phase3_identified``).
    """
    success = {int(p["trial"]): p for p in summary["success"]}
    consistency = summary["module_consistency"]
    known = {k: v for k, v in consistency.items() if v is not None}
    worst = min(known, key=known.get) if known else None
    unlearnt = sorted(k for k, v in consistency.items() if v is None)
    point = success.get(SUCCESS_TRIAL) or (summary["success"][-1] if summary["success"] else None)
    lowest = None
    if point and point["per_object"]:
        name = min(point["per_object"], key=point["per_object"].get)
        told = (summary.get("phase3_identified") or {}).get(name)
        lowest = {"object": name, "success": float(point["per_object"][name]),
                  "trial": int(point["trial"]),
                  "identified": None if told is None else int(told["identified"]),
                  "trials": None if told is None else int(told["trials"])}
    at = {t: success.get(t) for t, _ in SUCCESS_POINTS}
    criteria = {
        "modules": summary["modules"] == len(consistency),
        "consistency": bool(consistency) and not unlearnt
                       and all(v >= CONSISTENCY_MIN for v in known.values()),
        "bijection": bool(summary["hebbian_bijection"]),
        "success": at[SUCCESS_TRIAL] is not None
                   and float(at[SUCCESS_TRIAL]["mean"]) >= SUCCESS_MIN,
    }
    return {
        "directory": directory, "config": config, "objects": objects,
        "seed": int(summary["seed"] if seed is None else seed),
        "modules": int(summary["modules"]), "training_objects": len(consistency),
        "min_consistency": None if worst is None else {"object": worst,
                                                        "value": float(known[worst])},
        "unlearnt_objects": unlearnt,
        "bijection": bool(summary["hebbian_bijection"]),
        "success": {str(t): None if p is None else
                    {"mean": float(p["mean"]),
                     "per_object": {k: float(v) for k, v in p["per_object"].items()}}
                    for t, p in at.items()},
        "curve": {"trial": [int(p["trial"]) for p in summary["success"]],
                  "mean": [float(p["mean"]) for p in summary["success"]]},
        "trials_to_80": summary.get("trials_to_80"),
        "wall_seconds": summary.get("wall_seconds"),
        "criteria": criteria,
        "all": all(criteria.values()),
        "lowest": lowest,
    }


def spread(values: Iterable[float | None]) -> dict[str, float] | None:
    """Mean, min, max and (population) standard deviation; ``None`` without values.

    >>> spread([0.5, 1.0, None])
    {'n': 2, 'mean': 0.75, 'min': 0.5, 'max': 1.0, 'std': 0.25}
    """
    xs = np.asarray([v for v in values if v is not None], dtype=np.float64)
    if xs.size == 0:
        return None
    return {"n": int(xs.size), "mean": float(xs.mean()), "min": float(xs.min()),
            "max": float(xs.max()), "std": float(xs.std())}


def aggregate(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Rows -> one group per (config, object set), sorted by those names."""
    keys = sorted({(r["config"], r["objects"]) for r in rows})
    groups = []
    for config, objects in keys:
        members = sorted((r for r in rows if (r["config"], r["objects"]) == (config, objects)),
                         key=lambda r: (r["seed"], r["directory"]))
        success = {}
        for t, _ in SUCCESS_POINTS:
            points = [r["success"][str(t)] for r in members]
            names = list(dict.fromkeys(n for p in points if p for n in p["per_object"]))
            success[str(t)] = {
                "mean": spread(p["mean"] if p else None for p in points),
                "per_object": {n: spread(p["per_object"].get(n) if p else None for p in points)
                               for n in names}}
        trials = sorted({t for r in members for t in r["curve"]["trial"]})
        by_trial = [dict(zip(r["curve"]["trial"], r["curve"]["mean"])) for r in members]
        curve = [spread(c.get(t) for c in by_trial) for t in trials]
        groups.append({
            "config": config, "objects": objects, "runs": len(members),
            "seeds": [r["seed"] for r in members],
            "criteria": {c: sum(1 for r in members if r["criteria"][c]) for c in CRITERIA},
            "all": sum(1 for r in members if r["all"]),
            "success": success,
            "wall_seconds": spread(r["wall_seconds"] for r in members),
            "curve": {"trial": trials, **{k: [s[k] for s in curve]
                                          for k in ("n", "mean", "min", "max", "std")}},
            "failing": [failure(r) for r in members if not r["all"]],
        })
    return groups


def failure(row: Mapping[str, Any]) -> dict[str, Any]:
    """What a failing run misses, criterion by criterion, and its lowest new object."""
    missed = {}
    crit = row["criteria"]
    if not crit["modules"]:
        missed["modules"] = f"{row['modules']} modules for {row['training_objects']} objects"
    if not crit["consistency"]:
        parts = [f"{o} has no module" for o in row["unlearnt_objects"]]
        worst = row["min_consistency"]
        if worst and worst["value"] < CONSISTENCY_MIN:
            parts.append(f"{worst['object']} {worst['value']:.4g} < {CONSISTENCY_MIN}")
        missed["consistency"] = ", ".join(parts) or "no training object"
    if not crit["bijection"]:
        missed["bijection"] = "no one-to-one module-word mapping"
    if not crit["success"]:
        at = row["success"][str(SUCCESS_TRIAL)]
        # 4 significant digits: 0.7975 must not print as 0.80, the threshold it misses.
        missed["success"] = (f"{at['mean']:.4g} < {SUCCESS_MIN} at trial {SUCCESS_TRIAL}" if at
                             else f"no evaluation at trial {SUCCESS_TRIAL}")
    return {"directory": row["directory"], "seed": row["seed"], "missed": missed,
            "lowest": row["lowest"]}


def build_report(runs: Sequence[Run], unfinished: Sequence[str] = (),
                 sources: Sequence[str] = (), note: str = "") -> dict[str, Any]:
    """The whole report as one JSON-able mapping (what ``--out PREFIX.json`` holds);
    ``note`` says where the runs came from (printed under the title)."""
    rows = [run_row(r.summary, config=r.config, objects=r.objects, directory=r.directory,
                    seed=r.seed) for r in runs]
    return {
        "note": note,
        "sources": list(sources),
        "thresholds": {"consistency_min": CONSISTENCY_MIN, "success_min": SUCCESS_MIN,
                       "success_trial": SUCCESS_TRIAL, "final_trial": FINAL_TRIAL},
        "criteria": {name: text for name, (_, text) in CRITERIA.items()},
        "groups": aggregate(rows),
        "runs": rows,
        "unfinished": list(unfinished),
    }


# ---------------------------------------------------------------- output

def seed_ranges(seeds: Iterable[int]) -> str:
    """Seeds as ranges.

    >>> seed_ranges([4, 0, 1, 2, 7, 9, 8])
    '0-2, 4, 7-9'
    """
    out: list[str] = []
    ordered = sorted(set(seeds))
    i = 0
    while i < len(ordered):
        j = i
        while j + 1 < len(ordered) and ordered[j + 1] == ordered[j] + 1:
            j += 1
        out.append(str(ordered[i]) if i == j else f"{ordered[i]}-{ordered[j]}")
        i = j + 1
    return ", ".join(out)


def _short(s: Mapping[str, float] | None) -> str:
    if s is None:
        return "-"
    if s["n"] == 1 or s["min"] == s["max"]:
        return f"{s['mean']:.2f}"
    return f"{s['mean']:.2f} ({s['min']:.2f}-{s['max']:.2f})"


def _full(s: Mapping[str, float] | None, runs: int) -> str:
    """Mean (min-max, sd); the number of runs too when some lack the value."""
    if s is None:
        return "-"
    fewer = f", n {s['n']}" if s["n"] < runs else ""
    if s["n"] == 1:
        return f"{s['mean']:.2f}" + (" (n 1)" if fewer else "")
    if s["min"] == s["max"]:
        return f"{s['mean']:.2f} (same on every run{fewer})"
    return f"{s['mean']:.2f} ({s['min']:.2f}-{s['max']:.2f}, sd {s['std']:.2f}{fewer})"


def _seeds_text(seeds: Sequence[int]) -> str:
    repeated = sorted(s for s, k in Counter(seeds).items() if k > 1)
    text = f"seed{'s' if len(set(seeds)) != 1 else ''} {seed_ranges(seeds)}"
    if repeated:
        text += f" (more than one run of seed{'s' if len(repeated) > 1 else ''} " \
                f"{seed_ranges(repeated)})"
    return text


def _table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


def to_markdown(report: Mapping[str, Any], figure: str | None = None) -> str:
    """The report as Markdown; ``figure`` is the file name of the plot to show beside it."""
    groups = report["groups"]
    n_runs = sum(g["runs"] for g in groups)
    lines = ["# lexlcm report", ""]
    if report.get("note"):
        lines += [report["note"], ""]
    sources = ", ".join(f"`{s}`" for s in report["sources"])
    lines.append(f"{n_runs} run{'s' if n_runs != 1 else ''} in {len(groups)} "
                 f"group{'s' if len(groups) != 1 else ''} (config / object set)"
                 + (f" from {sources}" if sources else "") + ".")
    if report["unfinished"]:
        lines.append("Not counted, unfinished (no summary.json): "
                     + ", ".join(f"`{d}`" for d in report["unfinished"]) + ".")
    lines += ["", "Criteria, each counted as runs meeting it:", ""]
    lines += [f"- **{CRITERIA[name][0] if name in CRITERIA else name}**: {text}"
              for name, text in report["criteria"].items()]
    lines += ["", ("Success is the labelling success rate of the new objects (section 3.5): "
                   "mean (min-max) over the runs; the tables per group add the population "
                   "standard deviation (sd), and the number of runs (n) where some runs have "
                   "no evaluation at that trial."), ""]
    if any(g["failing"] for g in groups):
        lines[-1:] = ["", (f"A failing run's lowest new object gives how many of its trials "
                           f"before trial {SUCCESS_TRIAL} went to the module of the training "
                           f"object with its word: all of them, and its behaviour was told "
                           f"but its look named wrong (the behaviour categoriser); fewer, and "
                           f"its behaviour was not told (the behaviour learner)."), ""]
    header = ["config", "objects", "runs", *(h for h, _ in CRITERIA.values()), "all four",
              *(heading for _, heading in SUCCESS_POINTS)]
    lines += _table(header, (
        [g["config"], g["objects"], g["runs"], *(g["criteria"][c] for c in CRITERIA), g["all"],
         *(_short(g["success"][str(t)]["mean"]) for t, _ in SUCCESS_POINTS)]
        for g in groups))
    if figure:
        lines += ["", f"![Fig. 13 over seeds: mean success per phase-3 trial]({figure})"]
    g_rows: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in sorted(report["runs"], key=lambda r: (r["seed"], r["directory"])):
        g_rows.setdefault((r["config"], r["objects"]), []).append(r)
    for g in groups:
        lines += ["", f"## {g['config']} / {g['objects']}", "",
                  (f"{g['runs']} run{'s' if g['runs'] != 1 else ''}, {_seeds_text(g['seeds'])}; "
                   f"all four criteria on {g['all']} of {g['runs']}."),
                  ""]
        names = list(dict.fromkeys(n for t, _ in SUCCESS_POINTS
                                   for n in g["success"][str(t)]["per_object"]))
        lines += _table(["success", *(heading for _, heading in SUCCESS_POINTS)],
                        [["mean of the new objects",
                          *(_full(g["success"][str(t)]["mean"], g["runs"])
                            for t, _ in SUCCESS_POINTS)]]
                        + [[name, *(_full(g["success"][str(t)]["per_object"].get(name), g["runs"])
                                    for t, _ in SUCCESS_POINTS)] for name in names])
        lines += ["", "Runs (in bold: a criterion missed):", ""]
        lines += _table(["seed", "modules", "lowest consistency", "bijection",
                         *(heading for _, heading in SUCCESS_POINTS), "all four",
                         "trials to 0.8", "wall s"],
                        (_run_cells(r) for r in g_rows[(g["config"], g["objects"])]))
        wall = g["wall_seconds"]
        if wall:
            lines += ["", (f"Wall time a run: {wall['mean']:.0f} s ({wall['min']:.0f}-"
                           f"{wall['max']:.0f}).")]
        if g["failing"]:
            lines += ["", "Runs that fail:", ""]
            lines += _table(["seed", "run", "fails", "lowest new object",
                             "its trials in its word's module"], (
                [f["seed"], f"`{f['directory']}`",
                 "; ".join(f"{c}: {why}" for c, why in f["missed"].items()),
                 "-" if f["lowest"] is None else
                 f"{f['lowest']['object']} {f['lowest']['success']:.2f} "
                 f"(trial {f['lowest']['trial']})", _identified(f["lowest"])]
                for f in g["failing"]))
    return "\n".join(lines) + "\n"


def _identified(lowest: Mapping[str, Any] | None) -> str:
    """``k of n``: the lowest new object's trials before trial SUCCESS_TRIAL that went
    to its word's module (all of them: its look was named wrong, not its behaviour)."""
    if lowest is None or lowest.get("trials") is None:
        return "-"
    return f"{lowest['identified']} of {lowest['trials']}"


def _run_cells(row: Mapping[str, Any]) -> list[str]:
    """A run's line of the per-run table."""
    crit = row["criteria"]
    worst = row["min_consistency"]
    consistency = "-" if worst is None else f"{worst['value']:.2f}"
    if worst is not None and worst["value"] < 1:
        consistency += f" ({worst['object']})"
    if row["unlearnt_objects"]:
        consistency += " " + ", ".join(f"{o}: none" for o in row["unlearnt_objects"])

    def mark(ok: bool, text: str) -> str:
        return text if ok else f"**{text}**"

    success = [("-" if p is None else f"{p['mean']:.2f}")
               for p in (row["success"][str(t)] for t, _ in SUCCESS_POINTS)]
    judged = [t for t, _ in SUCCESS_POINTS].index(SUCCESS_TRIAL)
    success[judged] = mark(crit["success"], success[judged])
    return [str(row["seed"]), mark(crit["modules"], str(row["modules"])),
            mark(crit["consistency"], consistency),
            mark(crit["bijection"], "yes" if row["bijection"] else "no"),
            *success, "yes" if row["all"] else "**no**",
            "-" if row["trials_to_80"] is None else str(row["trials_to_80"]),
            "-" if row["wall_seconds"] is None else f"{row['wall_seconds']:.0f}"]


def to_json(report: Mapping[str, Any]) -> str:
    """The report as JSON text."""
    return json.dumps(report, indent=2) + "\n"


def write_report(report: Mapping[str, Any], prefix: str | Path) -> list[Path]:
    """Write ``PREFIX.md``, ``PREFIX.json`` and the plot ``PREFIX_fig13.png``."""
    from lexlcm.experiment.plots import draw_success_over_seeds, save

    prefix = Path(prefix)
    prefix.parent.mkdir(parents=True, exist_ok=True)
    figure = prefix.with_name(prefix.name + "_fig13.png")
    curves = [dict(g["curve"], label=f"{g['config']} / {g['objects']}", n=g["runs"])
              for g in report["groups"]]
    save(draw_success_over_seeds(curves), figure)
    markdown = prefix.with_name(prefix.name + ".md")
    markdown.write_text(to_markdown(report, figure=figure.name))
    data = prefix.with_name(prefix.name + ".json")
    data.write_text(to_json(report))
    return [markdown, data, figure]


def main(args) -> int:
    runs, unfinished = load_runs(args.dirs)
    report = build_report(runs, unfinished, sources=[str(d) for d in args.dirs],
                          note=getattr(args, "note", None) or "")
    prefix = Path(args.out) if args.out else Path(args.dirs[0]) / "report"
    written = write_report(report, prefix)
    print(to_markdown(report), end="")
    print("\nwritten: " + ", ".join(str(p) for p in written))
    return 0
