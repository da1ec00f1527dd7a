"""Figs. 11-13 and the over-seeds plot: what a reader needs is on them, legibly."""

from __future__ import annotations

import json

import matplotlib.pyplot as plt
import numpy as np
import pytest

from lexlcm.errors import LexlcmError
from lexlcm.experiment import plots

TRAINING = ["ball", "box", "cylinder", "car"]


def trial(i, obj, module, n_modules, phase=1, created=False):
    errors = [float(np.nan)] * n_modules
    errors[module] = 0.1 * (i % 7)
    return {"event": "trial", "phase": phase, "trial": i, "object": obj, "module": module,
            "created": created, "n_modules": n_modules, "action_value_error": errors}


def make_events():
    """Phase 1 in blocks 5, 3, 2, 1, 1 ... over four objects, 4 labels each, 6 phase-3 trials."""
    events, i = [], 0
    made = {}
    for block in [5, 3, 2, 1, 1, 1, 1, 1]:
        for m, obj in enumerate(TRAINING):
            for _ in range(block):
                created = obj not in made
                made.setdefault(obj, m)
                events.append(trial(i, obj, m, len(made), created=created))
                i += 1
    words = []
    for k, obj in enumerate(TRAINING * 4):
        if obj not in words:
            words.append(obj)
        weights = [[(0.1 if TRAINING[m] == w else -0.1) * (k + 1) / 4 for w in words]
                   for m in range(4)]
        events.append({"event": "label", "count": k + 1, "object": obj, "word": obj,
                       "labels": list(words), "hebbian": weights, "n_modules": 4})
    for t in range(7):
        if t:
            obj = ["new_ball", "new_box", "new_cylinder", "new_car"][(t - 1) % 4]
            events.append(trial(i, obj, (t - 1) % 4, 4, phase=3))
            i += 1
        per = {n: min(1.0, 0.2 * t) for n in ["new_ball", "new_box", "new_cylinder", "new_car"]}
        events.append({"event": "evaluation", "trial": t, "mean": float(np.mean(list(per.values()))),
                       "per_object": per})
    return events


@pytest.fixture
def events():
    return make_events()


def integer_ticks(ax):
    ticks = [t for t in ax.get_xticks() if ax.get_xlim()[0] <= t <= ax.get_xlim()[1]]
    return ticks and all(float(t).is_integer() for t in ticks)


def test_fig11_marks_objects_as_bands_and_keeps_legends_off_the_data(events):
    fig = plots.draw_fig11(events)
    try:
        ax, strip = fig.axes
        # no rotated text anywhere: object names are in a legend, not under the ticks
        texts = [t for a in fig.axes for t in a.texts]
        assert texts and all(t.get_rotation() == 0 for t in texts)
        # one band per run of an object: 4 objects x 8 rounds in phase 1, 6 in phase 3
        assert len(strip.patches) == 4 * 8 + 6
        # the phase-3 bands are hatched, the phase-1 ones not
        assert [bool(p.get_hatch()) for p in strip.patches] == [False] * 32 + [True] * 6
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        data_box = ax.get_window_extent(renderer)
        for a in fig.axes:
            legend = a.get_legend()
            assert legend is not None
            assert not legend.get_window_extent(renderer).overlaps(data_box)
        assert integer_ticks(strip)
        names = [t.get_text() for t in strip.get_legend().get_texts()]
        assert names == TRAINING + ["new_ball", "new_box", "new_cylinder", "new_car"]
    finally:
        plt.close(fig)


def test_a_new_object_shares_the_hue_of_its_class():
    colours = plots.object_colours(["ball", "box", "new_box", "new_ball", "odd"])
    paired = plt.get_cmap("Paired").colors
    # Paired: (light, dark) per hue; the training object dark, its new one light
    assert paired.index(colours["ball"]) == paired.index(colours["new_ball"]) + 1
    assert paired.index(colours["box"]) == paired.index(colours["new_box"]) + 1
    assert len(set(colours.values())) == 5


def test_object_blocks():
    assert plots.object_blocks(["a", "a", "b", "a"]) == [("a", 1, 2), ("b", 3, 3), ("a", 4, 4)]
    assert plots.object_blocks([]) == []


def test_fig12_is_one_panel_per_module_with_its_object_named(events):
    fig = plots.draw_fig12(events)
    try:
        panels = [a for a in fig.axes if a.get_visible()]
        assert len(panels) == 4
        assert [a.get_title() for a in panels] == [f"module {m} ({o})"
                                                   for m, o in enumerate(TRAINING)]
        for m, ax in enumerate(panels):
            lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 16]
            assert len(lines) == 4  # one a word (the zero line has two points)
            widths = [ln.get_linewidth() for ln in lines]
            # the module's own word (its index in the legend order) is the thick one
            assert widths.index(max(widths)) == m and sorted(widths)[-2] < max(widths)
            assert integer_ticks(ax)
        (legend,) = fig.legends
        assert [t.get_text() for t in legend.get_texts()] == [f"'{w}'" for w in TRAINING]
        assert min(t.get_fontsize() for t in legend.get_texts()) >= 8
    finally:
        plt.close(fig)


def test_fig12_follows_each_word_by_name_as_words_arrive(events):
    """A word's weight is read by its name in each event's label list, not by position."""
    fig = plots.draw_fig12(events)
    try:
        ax = fig.axes[0]
        lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 16]
        box = lines[1].get_ydata()  # module 0's weight to 'box'
        # 'box' is first given at label 2: no weight before, -0.1 * 2 / 4 at label 2
        assert np.isnan(box[0]) and box[1] == pytest.approx(-0.05)
    finally:
        plt.close(fig)


def test_fig13_and_over_seeds_have_integer_trial_ticks(events):
    fig = plots.draw_fig13(events)
    try:
        assert integer_ticks(fig.axes[0])
    finally:
        plt.close(fig)
    curve = {"trial": [0, 1, 2], "mean": [0.1, 0.5, 0.9], "std": [0.0, 0.2, 0.1],
             "min": [0.1, 0.2, 0.8], "max": [0.1, 0.7, 1.0]}
    fig = plots.draw_success_over_seeds([dict(curve, label="a / x", n=3),
                                         dict(curve, label="b / x", n=1)])
    try:
        ax = fig.axes[0]
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert labels == ["a / x (3 runs)", "b / x (1 run)"]
        # the band is mean +-1 std clipped to [0, 1]: at trial 2, 0.8 to 1.0
        band = ax.collections[0].get_paths()[0].vertices
        assert band[:, 1].max() == pytest.approx(1.0)
        assert band[:, 1].min() == pytest.approx(0.1)
        assert integer_ticks(ax)
    finally:
        plt.close(fig)


def test_plot_results_redraws_the_three_figures(tmp_path, events):
    (tmp_path / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
    written = plots.plot_results(tmp_path)
    assert [p.name for p in written] == ["fig11_action_value_error.png", "fig12_hebbian.png",
                                         "fig13_success.png"]
    for p in written:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.filterwarnings("error")
def test_a_run_killed_before_its_first_trial_still_plots(tmp_path):
    """An events.jsonl with no trial, label or evaluation draws empty figures, no warning."""
    (tmp_path / "events.jsonl").write_text('{"event": "phase", "phase": 1}\n')
    assert len(plots.plot_results(tmp_path)) == 3


def test_a_drawing_writes_what_plot_results_writes(tmp_path, events):
    (tmp_path / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
    drawing = plots.Drawing(tmp_path)
    written = drawing.join()
    assert [p.name for p in written] == ["fig11_action_value_error.png", "fig12_hebbian.png",
                                         "fig13_success.png"]
    for p in written:  # the second figure comes from the forked process
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_figure_that_fails_in_the_drawing_process_is_an_error(tmp_path, events,
                                                                monkeypatch):
    (tmp_path / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))

    def broken(events, path):
        raise ValueError("no such data")

    monkeypatch.setattr(plots, "fig12_hebbian", broken)
    drawing = plots.Drawing(tmp_path)
    with pytest.raises(LexlcmError, match="plot fig12_hebbian.png: the drawing process exited"):
        drawing.join()
    assert (tmp_path / "fig11_action_value_error.png").exists()
