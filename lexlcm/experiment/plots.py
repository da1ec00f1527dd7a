"""Plots in the manner of the paper's Figs. 11, 12 and 13, from a results directory.

``lexlcm plot DIR`` redraws them from ``DIR/events.jsonl`` (and, for a sweep,
``DIR/sweep.json``). Each figure has a ``draw_*`` function that returns the
matplotlib figure (what the tests inspect) and a function that writes it as PNG.
Matplotlib runs on the Agg backend: no display needed.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from lexlcm.errors import LexlcmError  # noqa: E402
from lexlcm.experiment.protocol import read_events  # noqa: E402

_STYLES = ["-", "--", ":", "-.", (0, (5, 1)), (0, (3, 1, 1, 1)), (0, (1, 3))]
# Objects get light/dark pairs of one hue: a training object the dark one, the new
# object of its class ("new_<name>") the light one, so a class reads as one hue.
_PAIRED = plt.get_cmap("Paired").colors
_DPI = 120


def _count_ticks(axis) -> None:
    """Integer ticks at 1, 2, 5 or 10 steps: the axis counts trials or labels."""
    axis.set_major_locator(MaxNLocator(integer=True, steps=[1, 2, 5, 10]))


def save(fig: Figure, path: str | Path) -> Path:
    """Write a figure as PNG and close it."""
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return Path(path)


def _trials(events: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [e for e in events if e.get("event") == "trial"]


def object_blocks(objects: Sequence[str]) -> list[tuple[str, int, int]]:
    """Runs of one object in a row as ``(name, first trial, last trial)``, trials from 1.

    >>> object_blocks(["ball", "ball", "box", "ball"])
    [('ball', 1, 2), ('box', 3, 3), ('ball', 4, 4)]
    """
    blocks: list[tuple[str, int, int]] = []
    for i, name in enumerate(objects, start=1):
        if blocks and blocks[-1][0] == name and blocks[-1][2] == i - 1:
            blocks[-1] = (name, blocks[-1][1], i)
        else:
            blocks.append((name, i, i))
    return blocks


def object_colours(objects: Sequence[str]) -> dict[str, Any]:
    """A colour for each object name, in order of first appearance (see ``_PAIRED``)."""
    colours: dict[str, Any] = {}
    pair = 0
    for name in dict.fromkeys(objects):
        base = name[len("new_"):] if name.startswith("new_") else None
        if base in colours and f"new_{base}" not in colours:
            colours[name] = _PAIRED[(_PAIRED.index(colours[base]) - 1) % len(_PAIRED)]
            continue
        colours[name] = _PAIRED[(2 * pair + 1) % len(_PAIRED)]
        pair += 1
    return colours


def module_objects(events: list[dict[str, Any]]) -> dict[int, list[str]]:
    """Module -> the training objects whose phase-1 trials it took most often."""
    out: dict[int, list[str]] = {}
    trials = [e for e in _trials(events) if e.get("phase") == 1 and int(e["module"]) >= 0]
    for name in dict.fromkeys(e["object"] for e in trials):
        m = Counter(int(e["module"]) for e in trials if e["object"] == name).most_common(1)[0][0]
        out.setdefault(m, []).append(name)
    return out


def draw_fig11(events: list[dict[str, Any]], dq_threshold: float = 1.0) -> Figure:
    """Fig. 11: action value error of each module against trials, new modules marked.

    Under the axis a strip of coloured bands shows which object each trial was
    with (hatched: phase 3); the legends sit outside the data, on the right.
    """
    trials = _trials(events)
    fig, (ax, strip) = plt.subplots(2, 1, sharex=True, figsize=(10, 4.8),
                                    gridspec_kw=dict(height_ratios=[12, 1], hspace=0.08))
    n_modules = max((len(e["action_value_error"]) for e in trials), default=0)
    x = np.arange(1, len(trials) + 1)
    colours = plt.get_cmap("tab10").colors
    for m in range(n_modules):
        y = [e["action_value_error"][m] if m < len(e["action_value_error"]) else np.nan
             for e in trials]
        ax.plot(x, y, color=colours[m % len(colours)], linestyle=_STYLES[m % len(_STYLES)],
                marker=".", label=f"module {m}")
    created = [(i + 1, int(e["module"])) for i, e in enumerate(trials) if e.get("created")]
    for k, (trial, module) in enumerate(created):
        ax.axvline(trial, color="grey", alpha=0.4, linewidth=0.8)
        # Alternate heights so that the marks of modules made a few trials apart stay apart.
        close = k > 0 and trial - created[k - 1][0] < 4 and k % 2 == 1
        ax.text(trial + 0.3, 0.93 if close else 0.99, f"new {module}", fontsize=7,
                color="grey", va="top", transform=ax.get_xaxis_transform())
    phase3 = next((i for i, e in enumerate(trials) if e.get("phase") == 3), None)
    ax.axhline(dq_threshold, color="k", linewidth=0.8, linestyle="--", label="DQ threshold")
    ax.set_ylabel("action value error\nof the trial (eq. 7)")
    ax.set_title("Fig. 11: action value error of each learning module")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, title="modules",
              title_fontsize=8, frameon=False)

    objects = [e["object"] for e in trials]
    palette = object_colours(objects)
    # Hatched: an object first met in phase 3 (a new object).
    new_objects = set(objects[phase3:]) - set(objects[:phase3]) if phase3 is not None else set()
    for name, first, last in object_blocks(objects):
        strip.axvspan(first - 0.5, last + 0.5, facecolor=palette[name], edgecolor="white",
                      hatch="///" if name in new_objects else None, linewidth=0.5)
    strip.set_yticks([])
    strip.set_ylabel("object", rotation=0, ha="right", va="center", fontsize=8)
    strip.set_xlim(0.5, max(len(trials), 1) + 0.5)
    strip.set_xlabel("trial")
    _count_ticks(strip.xaxis)
    handles = [Patch(facecolor=palette[name], edgecolor="white",
                     hatch="///" if name in new_objects else None, label=name)
               for name in palette]
    strip.legend(handles=handles, loc="lower left", bbox_to_anchor=(1.01, -0.5), fontsize=8,
                 title="objects (hatched:\nphase 3)", title_fontsize=8, frameon=False)
    fig.subplots_adjust(left=0.09, right=0.83, top=0.92, bottom=0.12)
    return fig


def fig11_action_value_error(events: list[dict[str, Any]], path: Path,
                             dq_threshold: float = 1.0) -> Path:
    """Write Fig. 11 (see :func:`draw_fig11`) to ``path``."""
    return save(draw_fig11(events, dq_threshold), path)


def draw_fig12(events: list[dict[str, Any]]) -> Figure:
    """Fig. 12: Hebbian weights against the number of labels given, one panel a module.

    Each panel holds a module's weights to every word, one colour a word in every
    panel; the word of the module's own object (by phase 1) is drawn thick.
    """
    labels = [e for e in events if e.get("event") == "label"]
    owner = module_objects(events)
    word_of = {e["object"]: e["word"] for e in labels}
    words = list(dict.fromkeys(e["word"] for e in labels))
    # Legend order follows the modules: module 0's word first.
    own_words = [word_of[o] for m in sorted(owner) for o in owner[m] if o in word_of]
    words = list(dict.fromkeys(own_words + words))
    rows = max((len(e["hebbian"]) for e in labels), default=0)
    ncols = max(1, math.ceil(math.sqrt(rows)))
    nrows = max(1, math.ceil(rows / ncols))
    fig, axes = plt.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False,
                             figsize=(2.9 * ncols + 1.6, 2.3 * nrows + 0.9))
    colours = plt.get_cmap("tab10").colors
    x = np.arange(1, len(labels) + 1)
    for m in range(nrows * ncols):
        ax = axes[m // ncols][m % ncols]
        if m >= rows:
            ax.set_visible(False)
            continue
        own = {word_of.get(o) for o in owner.get(m, [])}
        for n, word in enumerate(words):
            y = []
            for e in labels:
                w, present = e["hebbian"], e["labels"]
                k = present.index(word) if word in present else None
                y.append(w[m][k] if k is not None and m < len(w) and k < len(w[m]) else np.nan)
            ax.plot(x, y, color=colours[n % len(colours)], linewidth=2.4 if word in own else 1.2)
        ax.axhline(0, color="grey", linewidth=0.6)
        title = f"module {m}" + (f" ({', '.join(owner[m])})" if owner.get(m) else "")
        ax.set_title(title, fontsize=9)
        _count_ticks(ax.xaxis)
        # Tick labels on the outer panels only: the bottom one of each column (which
        # may stand above an empty slot) and the left column.
        ax.tick_params(labelsize=8, labelbottom=m + ncols >= rows, labelleft=m % ncols == 0)
    fig.suptitle("Fig. 12: weight transition of the Hebbian network")
    fig.supxlabel("number of labels given", fontsize=10)
    fig.supylabel("Hebbian weight W", fontsize=10)
    if words:
        handles = [Line2D([], [], color=colours[n % len(colours)], linewidth=1.8)
                   for n in range(len(words))]
        fig.legend(handles, [f"'{w}'" for w in words], loc="center right", fontsize=9,
                   title="label\n(thick: the\nmodule's own)", title_fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1 - 1.5 / fig.get_figwidth(), 1))
    return fig


def fig12_hebbian(events: list[dict[str, Any]], path: Path) -> Path:
    """Write Fig. 12 (see :func:`draw_fig12`) to ``path``."""
    return save(draw_fig12(events), path)


def draw_fig13(events: list[dict[str, Any]]) -> Figure:
    """Fig. 13: labelling success of each new object and their mean against trials."""
    evals = [e for e in events if e.get("event") == "evaluation"]
    fig, ax = plt.subplots(figsize=(9, 4))
    if evals:
        x = [e["trial"] for e in evals]
        for i, name in enumerate(evals[0]["per_object"]):
            ax.plot(x, [e["per_object"].get(name, np.nan) for e in evals],
                    linestyle=_STYLES[i % len(_STYLES)], marker=".", label=name)
        ax.plot(x, [e["mean"] for e in evals], color="k", linewidth=2, label="mean")
    ax.axhline(0.8, color="grey", linewidth=0.8, linestyle="--")
    _success_axes(ax, "labelling success rate", "Fig. 13: association of labels to new objects")
    if evals:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    return fig


def fig13_success(events: list[dict[str, Any]], path: Path) -> Path:
    """Write Fig. 13 (see :func:`draw_fig13`) to ``path``."""
    return save(draw_fig13(events), path)


def draw_success_over_seeds(curves: Sequence[dict[str, Any]], title: str = "Fig. 13 over seeds",
                            band: str = "std") -> Figure:
    """Mean labelling success against phase-3 trials, one line a group of runs.

    Args:
        curves: one mapping a line: ``label``, ``trial``, ``mean``, ``std``, ``min``,
            ``max`` (lists over the trials), ``n`` (runs).
        title: the figure's title.
        band: ``"std"`` (mean +-1 std, clipped to [0, 1]) or ``"minmax"``.
    """
    fig, ax = plt.subplots(figsize=(10, 4.2))
    colours = plt.get_cmap("tab10").colors
    for i, c in enumerate(curves):
        x = np.asarray(c["trial"])
        mean = np.asarray(c["mean"], dtype=float)
        if band == "minmax":
            low, high = np.asarray(c["min"], dtype=float), np.asarray(c["max"], dtype=float)
        else:
            std = np.asarray(c["std"], dtype=float)
            low, high = np.clip(mean - std, 0, 1), np.clip(mean + std, 0, 1)
        colour = colours[i % len(colours)]
        ax.fill_between(x, low, high, color=colour, alpha=0.18, linewidth=0)
        ax.plot(x, mean, color=colour, linestyle=_STYLES[i % len(_STYLES)], linewidth=1.8,
                label=f"{c['label']} ({c['n']} run{'s' if c['n'] != 1 else ''})")
    ax.axhline(0.8, color="grey", linewidth=0.8, linestyle="--")
    _success_axes(ax, "mean labelling success rate", title)
    if curves:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False,
                  title="band: " + ("min-max" if band == "minmax" else "±1 std") + " over runs",
                  title_fontsize=8)
    fig.tight_layout()
    return fig


def _success_axes(ax, ylabel: str, title: str) -> None:
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("interaction trials with the new objects")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    _count_ticks(ax.xaxis)


def sweep_success(sweep: dict[str, Any], path: Path) -> Path:
    """Write the success curve of a ``lexlcm run --seeds`` sweep, mean and min-max band."""
    curve = dict(sweep, label="mean", n=len(sweep["seeds"]))
    return save(draw_success_over_seeds([curve], band="minmax"), path)


def _figures(directory: Path, dq_threshold: float | None) -> list[tuple[Any, tuple, Path]]:
    """``(function, arguments, path)`` of every plot a results directory has data for."""
    figures: list[tuple[Any, tuple, Path]] = []
    events_file = directory / "events.jsonl"
    if events_file.exists():
        events = read_events(events_file)
        if dq_threshold is None:
            dq_threshold = _dq_threshold(directory)
        path = directory / "fig11_action_value_error.png"
        figures.append((fig11_action_value_error, (events, path, dq_threshold), path))
        path = directory / "fig12_hebbian.png"
        figures.append((fig12_hebbian, (events, path), path))
        path = directory / "fig13_success.png"
        figures.append((fig13_success, (events, path), path))
    sweep_file = directory / "sweep.json"
    # a grid's top-level sweep.json lists its runs; each group's has the success curves
    sweep = json.loads(sweep_file.read_text()) if sweep_file.exists() else {}
    if "success" in sweep:
        path = directory / "sweep_success.png"
        figures.append((sweep_success, (sweep["success"], path), path))
    if not figures:
        raise LexlcmError(f"{directory}: no events.jsonl or sweep.json to plot")
    return figures


def plot_results(directory: str | Path, dq_threshold: float | None = None) -> list[Path]:
    """Draw every plot a results directory has data for; return the files written."""
    return [draw(*args) for draw, args, _ in _figures(Path(directory), dq_threshold)]


class Drawing:
    """The plots of a results directory being drawn while the caller does other work.

    The second figure is drawn by a forked process and the others by a thread of
    this one, so that two cores draw at once; :meth:`join` waits for all. Start it
    while this process has no other thread (a fork copies only the calling one).
    """

    def __init__(self, directory: str | Path, dq_threshold: float | None = None):
        import multiprocessing
        import threading

        figures = _figures(Path(directory), dq_threshold)
        self.paths = [path for _, _, path in figures]
        forked = figures[1:2]
        self._process = None
        if forked:
            draw, args, _ = forked[0]
            self._process = multiprocessing.get_context("fork").Process(
                target=draw, args=args, name=f"plot {forked[0][2].name}", daemon=True)
            self._process.start()
        self._error: BaseException | None = None
        here = [figures[0], *figures[2:]]
        self._thread = threading.Thread(target=self._draw, args=(here,), daemon=True)
        self._thread.start()

    def _draw(self, figures: list[tuple[Any, tuple, Path]]) -> None:
        try:
            for draw, args, _ in figures:
                draw(*args)
        except BaseException as e:  # re-raised by join, in the caller's thread
            self._error = e

    def join(self) -> list[Path]:
        """The files written, once every figure is; the error of a figure that failed."""
        self._thread.join()
        if self._process is not None:
            self._process.join()
            if self._process.exitcode != 0:
                raise LexlcmError(f"{self._process.name}: the drawing process exited with "
                                  f"status {self._process.exitcode}")
        if self._error is not None:
            raise self._error
        return self.paths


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
