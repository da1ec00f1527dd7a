"""Plots in the manner of the paper's Figs. 11, 12 and 13, from a results directory.

``lexlcm plot DIR`` redraws them from ``DIR/events.jsonl`` (and, for a sweep,
``DIR/sweep.json``). Matplotlib runs on the Agg backend: no display needed.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lexlcm.errors import LexlcmError  # noqa: E402
from lexlcm.experiment.protocol import read_events  # noqa: E402

_STYLES = ["-", "--", ":", "-.", (0, (5, 1)), (0, (3, 1, 1, 1)), (0, (1, 3))]


def _finish(fig, ax, path: Path, xlabel: str, ylabel: str, title: str, *,
            legend: dict[str, Any], labelpad: float | None = None) -> Path:
    """Label, title and legend a figure, write it as PNG and close it."""
    ax.set_xlabel(xlabel, labelpad=labelpad)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(**legend)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def fig11_action_value_error(events: list[dict[str, Any]], path: Path,
                             dq_threshold: float = 1.0) -> Path:
    """Fig. 11: action value error of each module against trials, new modules marked."""
    trials = [e for e in events if e.get("event") == "trial"]
    fig, ax = plt.subplots(figsize=(8, 4))
    n_modules = max((len(e["action_value_error"]) for e in trials), default=0)
    x = np.arange(1, len(trials) + 1)
    for m in range(n_modules):
        y = [e["action_value_error"][m] if m < len(e["action_value_error"]) else np.nan
             for e in trials]
        ax.plot(x, y, linestyle=_STYLES[m % len(_STYLES)], marker=".", label=f"module {m}")
    for i, e in enumerate(trials):
        if e.get("created"):
            ax.axvline(i + 1, color="grey", alpha=0.4, linewidth=0.8)
            ax.text(i + 1.1, 0.98, f"new {e['module']}", transform=ax.get_xaxis_transform(),
                    fontsize=7, color="grey", va="top")
    phase3 = next((i for i, e in enumerate(trials) if e.get("phase") == 3), None)
    if phase3 is not None:
        ax.axvspan(phase3 + 0.5, len(trials) + 0.5, color="tab:blue", alpha=0.06,
                   label="new objects")
    ax.axhline(dq_threshold, color="k", linewidth=0.8, linestyle="--", label="DQ threshold")
    objects = [e["object"] for e in trials]
    for i in range(len(objects)):
        if i == 0 or objects[i] != objects[i - 1]:
            ax.text(i + 1, -0.08, objects[i], transform=ax.get_xaxis_transform(), fontsize=6,
                    rotation=60, ha="left", va="top")
    return _finish(fig, ax, path, "trial",
                   "action value error of the trial (eq. 7)",
                   "Fig. 11: action value error of each learning module",
                   legend=dict(fontsize=7, ncol=3), labelpad=22)


def fig12_hebbian(events: list[dict[str, Any]], path: Path) -> Path:
    """Fig. 12: Hebbian weights against the number of labels given."""
    labels = [e for e in events if e.get("event") == "label"]
    fig, ax = plt.subplots(figsize=(7, 4))
    if labels:
        words = labels[-1]["labels"]
        rows = max(len(e["hebbian"]) for e in labels)
        for m in range(rows):
            for n, word in enumerate(words):
                y = []
                for e in labels:
                    w = e["hebbian"]
                    y.append(w[m][n] if m < len(w) and n < len(w[m]) else np.nan)
                ax.plot(range(1, len(labels) + 1), y, linestyle=_STYLES[m % len(_STYLES)],
                        label=f"module {m} - '{word}'")
    return _finish(fig, ax, path, "number of labels given",
                   "Hebbian weight W",
                   "Fig. 12: weight transition of the Hebbian network",
                   legend=dict(fontsize=6, ncol=2))


def fig13_success(events: list[dict[str, Any]], path: Path) -> Path:
    """Fig. 13: labelling success of each new object and their mean against trials."""
    evals = [e for e in events if e.get("event") == "evaluation"]
    fig, ax = plt.subplots(figsize=(7, 4))
    if evals:
        x = [e["trial"] for e in evals]
        for i, name in enumerate(evals[0]["per_object"]):
            ax.plot(x, [e["per_object"].get(name, np.nan) for e in evals],
                    linestyle=_STYLES[i % len(_STYLES)], marker=".", label=name)
        ax.plot(x, [e["mean"] for e in evals], color="k", linewidth=2, label="mean")
    ax.axhline(0.8, color="grey", linewidth=0.8, linestyle="--")
    ax.set_ylim(-0.02, 1.02)
    return _finish(fig, ax, path, "interaction trials with the new objects",
                   "labelling success rate",
                   "Fig. 13: association of labels to new objects",
                   legend=dict(fontsize=7))


def sweep_success(sweep: dict[str, Any], path: Path) -> Path:
    """Mean and spread (min-max band, +-1 std) of the success curve over seeds."""
    fig, ax = plt.subplots(figsize=(7, 4))
    x = np.asarray(sweep["trial"])
    mean, std = np.asarray(sweep["mean"]), np.asarray(sweep["std"])
    ax.fill_between(x, sweep["min"], sweep["max"], alpha=0.15, label="min-max")
    ax.fill_between(x, mean - std, mean + std, alpha=0.3, label="+-1 std")
    ax.plot(x, mean, color="k", label=f"mean over {len(sweep['seeds'])} seeds")
    ax.axhline(0.8, color="grey", linewidth=0.8, linestyle="--")
    ax.set_ylim(-0.02, 1.02)
    return _finish(fig, ax, path, "interaction trials with the new objects",
                   "mean labelling success rate",
                   "Fig. 13 over seeds",
                   legend=dict(fontsize=7))


def plot_results(directory: str | Path, dq_threshold: float | None = None) -> list[Path]:
    """Draw every plot a results directory has data for; return the files written."""
    directory = Path(directory)
    written: list[Path] = []
    events_file = directory / "events.jsonl"
    if events_file.exists():
        events = read_events(events_file)
        if dq_threshold is None:
            dq_threshold = _dq_threshold(directory)
        written.append(fig11_action_value_error(events, directory / "fig11_action_value_error.png",
                                                dq_threshold))
        written.append(fig12_hebbian(events, directory / "fig12_hebbian.png"))
        written.append(fig13_success(events, directory / "fig13_success.png"))
    sweep_file = directory / "sweep.json"
    if sweep_file.exists():
        written.append(sweep_success(json.loads(sweep_file.read_text())["success"],
                                     directory / "sweep_success.png"))
    if not written:
        raise LexlcmError(f"{directory}: no events.jsonl or sweep.json to plot")
    return written


def _dq_threshold(directory: Path) -> float:
    import yaml

    cfg = directory / "config.yaml"
    if cfg.exists():
        data = yaml.safe_load(cfg.read_text()) or {}
        try:
            return float(data["learner"]["behavior"]["dq_threshold"])
        except (KeyError, TypeError, ValueError):
            pass
    return 1.0


def main(args) -> int:
    for path in plot_results(args.results):
        print(path)
    return 0
