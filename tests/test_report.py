"""``lexlcm report``: criteria, grouping, spreads and errors, on hand-made run directories."""

from __future__ import annotations

import doctest
import json
import math
import re
from pathlib import Path

import pytest
import yaml

from lexlcm.cli import main as cli_main
from lexlcm.config.loader import load_config
from lexlcm.errors import LexlcmError
from lexlcm.experiment import report
from lexlcm.experiment.report import (aggregate, build_report, config_identity, load_runs,
                                      object_set_name, run_row, to_json, to_markdown, write_report)

NEW = ("new_ball", "new_box", "new_cylinder", "new_car")


def summary(seed: int = 0, *, modules: int = 4, consistency: dict | None = None,
            bijection: bool = True, at: dict | None = None) -> dict:
    """A summary.json of four training objects; ``at``: trial -> per-object success.

    The default run meets all four criteria: at trial 12 the new objects score
    1.0, 1.0, 0.8, 0.6 (mean 0.85).
    """
    at = at or {0: (0.0, 0.0, 0.25, 0.0), 12: (1.0, 1.0, 0.8, 0.6), 20: (1.0, 1.0, 1.0, 0.6)}
    success = [{"trial": t, "mean": sum(v) / len(v), "per_object": dict(zip(NEW, v))}
               for t, v in sorted(at.items())]
    return {"seed": seed, "modules": modules,
            "module_consistency": consistency or {"ball": 1.0, "box": 1.0, "cylinder": 0.95,
                                                  "car": 1.0},
            "hebbian_bijection": bijection, "success": success, "trials_to_80": 11,
            "wall_seconds": 60.0}


def write_run(directory: Path, s: dict, *, sweep: dict | None = None,
              config: dict | None = None) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "summary.json").write_text(json.dumps(s))
    (directory / "events.jsonl").write_text("")
    if sweep is not None:
        (directory / "sweep_run.json").write_text(json.dumps(sweep))
    config = config if config is not None else small_config(s["seed"])
    (directory / "config.yaml").write_text(yaml.safe_dump(config))
    return directory


def small_config(seed: int = 0, *, gamma: float = 0.3, objects: str | None = None,
                 prefix: str = "lexlcm1/") -> dict:
    return {"seed": seed, "lcm": {"url": None, "prefix": prefix},
            "learner": {"behavior": {"type": "multi_module_rl", "gamma": gamma}},
            "world": {"objects": objects}, "experiment": {"test_images_file": None}}


# ---------------------------------------------------------------- one run's criteria

def test_a_run_that_meets_all_four():
    row = run_row(summary())
    assert row["criteria"] == {"modules": True, "consistency": True, "bijection": True,
                               "success": True}
    assert row["all"] is True
    assert row["min_consistency"] == {"object": "cylinder", "value": 0.95}
    assert row["success"]["12"]["mean"] == pytest.approx(0.85)
    # lowest new object at trial 12: new_car 0.6
    assert row["lowest"] == {"object": "new_car", "success": 0.6, "trial": 12,
                             "identified": None, "trials": None}


@pytest.mark.parametrize("criterion, changes", [
    ("modules", {"modules": 5}),
    ("consistency", {"consistency": {"ball": 1.0, "box": 0.89, "cylinder": 1.0, "car": 1.0}}),
    ("bijection", {"bijection": False}),
    ("success", {"at": {0: (0, 0, 0, 0), 12: (1.0, 0.9, 0.6, 0.69), 20: (1, 1, 1, 1)}}),
], ids=["five-modules", "box-consistency-0.89", "no-bijection", "success-0.7975"])
def test_a_run_failing_exactly_one_criterion(criterion, changes):
    row = run_row(summary(**changes))
    failed = [name for name, ok in row["criteria"].items() if not ok]
    assert failed == [criterion]
    assert row["all"] is False
    missed = report.failure(row)["missed"]
    assert list(missed) == [criterion]
    if criterion == "success":
        # (1 + 0.9 + 0.6 + 0.69) / 4 = 0.7975: printed so that it cannot read as 0.80
        assert missed["success"] == "0.7975 < 0.8 at trial 12"
        assert row["lowest"] == {"object": "new_cylinder", "success": 0.6, "trial": 12,
                                 "identified": None, "trials": None}
    if criterion == "consistency":
        assert missed["consistency"] == "box 0.89 < 0.9"


def test_thresholds_themselves_pass():
    row = run_row(summary(consistency={"ball": 0.9, "box": 0.9, "cylinder": 0.9, "car": 0.9},
                          at={0: (0, 0, 0, 0), 12: (0.8, 0.8, 0.8, 0.8)}))
    assert row["criteria"]["consistency"] and row["criteria"]["success"]
    assert report.CONSISTENCY_MIN == 0.9 and report.SUCCESS_MIN == 0.8
    assert report.SUCCESS_TRIAL == 12


def test_an_object_without_module_fails_consistency():
    row = run_row(summary(consistency={"ball": 1.0, "box": None, "cylinder": 1.0, "car": 1.0}))
    assert row["criteria"]["consistency"] is False
    assert row["unlearnt_objects"] == ["box"]
    assert report.failure(row)["missed"]["consistency"] == "box has no module"


def test_a_run_without_an_evaluation_at_trial_12_fails_success():
    # a shortened run: evaluations at trials 0-2 only
    row = run_row(summary(at={0: (0, 0, 0, 0), 2: (1.0, 0.5, 0.0, 0.0)}))
    assert row["criteria"]["success"] is False
    assert row["success"]["12"] is None and row["success"]["20"] is None
    assert report.failure(row)["missed"]["success"] == "no evaluation at trial 12"
    # the lowest object then comes from the last evaluation (ties: the first named)
    assert row["lowest"] == {"object": "new_cylinder", "success": 0.0, "trial": 2,
                             "identified": None, "trials": None}


def test_a_failing_run_says_whether_its_lowest_object_was_told_by_behaviour():
    # new_cylinder lowest at trial 12 (0.1): all 3 of its trials went to its word's
    # module, so its look was named wrong; the table says "3 of 3"
    s = summary(at={0: (0, 0, 0, 0), 12: (1.0, 1.0, 0.1, 0.9)})
    s["phase3_identified"] = {"new_ball": {"trials": 3, "identified": 3},
                              "new_cylinder": {"trials": 3, "identified": 3}}
    row = run_row(s, config="c", objects="o", directory="run")
    assert row["lowest"]["identified"] == 3 and row["lowest"]["trials"] == 3
    text = to_markdown(build_report([report.Run("run", "c", "o", 0, s)]))
    assert "| its trials in its word's module |" in text
    assert re.search(r"new_cylinder 0\.10 \(trial 12\) \| 3 of 3 \|", text)
    # an older summary without the field: "-"
    del s["phase3_identified"]
    text = to_markdown(build_report([report.Run("run", "c", "o", 0, s)]))
    assert re.search(r"new_cylinder 0\.10 \(trial 12\) \| - \|", text)


# ---------------------------------------------------------------- groups

def test_aggregate_counts_means_and_spreads():
    # three runs of one group, hand-counted:
    #   seed 0: all four; mean at 12 = (1 + 1 + 0.8 + 0.6) / 4 = 0.85
    #   seed 1: fails success; at 12 (1, 0.8, 0.6, 0.4) -> 0.7
    #   seed 2: fails modules and bijection; at 12 (1, 1, 1, 0.6) -> 0.9
    rows = [run_row(summary(0), config="c", objects="o"),
            run_row(summary(1, at={0: (0, 0, 0, 0), 12: (1, 0.8, 0.6, 0.4),
                                   20: (1, 1, 1, 0.8)}), config="c", objects="o"),
            run_row(summary(2, modules=3, bijection=False,
                            at={0: (0.25, 0.25, 0.25, 0.25), 12: (1, 1, 1, 0.6)}),
                    config="c", objects="o")]
    (group,) = aggregate(rows)
    assert group["runs"] == 3 and group["seeds"] == [0, 1, 2]
    assert group["criteria"] == {"modules": 2, "consistency": 3, "bijection": 2, "success": 2}
    assert group["all"] == 1
    at12 = group["success"]["12"]["mean"]
    assert at12["n"] == 3
    assert at12["mean"] == pytest.approx((0.85 + 0.7 + 0.9) / 3)
    assert (at12["min"], at12["max"]) == (pytest.approx(0.7), pytest.approx(0.9))
    m = (0.85 + 0.7 + 0.9) / 3
    assert at12["std"] == pytest.approx(math.sqrt(((0.85 - m) ** 2 + (0.7 - m) ** 2
                                                   + (0.9 - m) ** 2) / 3))
    car = group["success"]["12"]["per_object"]["new_car"]
    assert car["mean"] == pytest.approx((0.6 + 0.4 + 0.6) / 3)
    assert (car["min"], car["max"]) == (0.4, 0.6)
    # before phase 3: seed 0 (0, 0, 0.25, 0) -> 0.0625, seed 1 -> 0, seed 2 -> 0.25
    before = group["success"]["0"]["mean"]
    assert before["mean"] == pytest.approx((0.0625 + 0 + 0.25) / 3)
    assert before["min"] == 0 and before["max"] == 0.25
    # trial 20: seed 2 has none, so two runs: (0.9 + 0.95) / 2
    at20 = group["success"]["20"]["mean"]
    assert at20["n"] == 2 and at20["mean"] == pytest.approx(0.925)
    assert group["curve"]["trial"] == [0, 12, 20]
    assert group["curve"]["n"] == [3, 3, 2]
    assert group["curve"]["mean"][1] == pytest.approx(at12["mean"])
    assert [f["seed"] for f in group["failing"]] == [1, 2]
    assert list(group["failing"][1]["missed"]) == ["modules", "bijection"]
    assert group["failing"][1]["missed"]["modules"] == "3 modules for 4 objects"


def test_groups_are_per_config_and_object_set():
    rows = [run_row(summary(s), config=c, objects=o)
            for s, c, o in [(0, "b", "x"), (1, "a", "y"), (2, "a", "x"), (3, "a", "x")]]
    groups = aggregate(rows)
    assert [(g["config"], g["objects"], g["seeds"]) for g in groups] == [
        ("a", "x", [2, 3]), ("a", "y", [1]), ("b", "x", [0])]


def test_spread_of_nothing_is_none():
    assert report.spread([None, None]) is None
    assert report.spread([0.5]) == {"n": 1, "mean": 0.5, "min": 0.5, "max": 0.5, "std": 0.0}


def test_doctests():
    assert doctest.testmod(report).failed == 0


# ---------------------------------------------------------------- runs on disk

def test_grouping_by_sweep_run_json(tmp_path):
    for config, objects, seeds in [("default", "shipped", [0, 1]), ("uv_edge", "gen3", [5])]:
        for seed in seeds:
            # summary says seed 99: the sweep's tag is what names the run
            write_run(tmp_path / "sweep" / f"{config}-{objects}" / f"s{seed}", summary(99),
                      sweep={"config": config, "objects": objects, "seed": seed})
    runs, unfinished = load_runs([tmp_path / "sweep"])
    assert unfinished == []
    assert sorted((r.config, r.objects, r.seed) for r in runs) == [
        ("default", "shipped", 0), ("default", "shipped", 1), ("uv_edge", "gen3", 5)]
    groups = build_report(runs)["groups"]
    assert [(g["config"], g["objects"], g["runs"], g["seeds"]) for g in groups] == [
        ("default", "shipped", 2, [0, 1]), ("uv_edge", "gen3", 1, [5])]


def test_grouping_by_fallback_from_config_yaml(tmp_path):
    # same config but for seed, prefix and test-image file: one group per object set
    write_run(tmp_path / "a", summary(0), config=small_config(0, prefix="lexlcm1/"))
    write_run(tmp_path / "b", summary(1), config=small_config(1, prefix="lexlcm2/"))
    gen = small_config(2, objects="sets/gen7.yaml")
    gen["experiment"]["test_images_file"] = "/tmp/elsewhere/test_images.npz"
    write_run(tmp_path / "c", summary(2), config=gen)
    # another gamma: another config
    write_run(tmp_path / "d", summary(3), config=small_config(3, gamma=0.5))
    runs, _ = load_runs([tmp_path])
    names = {Path(r.directory).name: (r.config, r.objects, r.seed) for r in runs}
    first = names["a"][0]
    assert first.startswith("unnamed-") and len(first) == len("unnamed-") + 8
    int(first[len("unnamed-"):], 16)
    assert names["a"] == (first, "shipped", 0)
    assert names["b"] == (first, "shipped", 1)
    assert names["c"] == (first, "gen7", 2)
    assert names["d"][0].startswith("unnamed-") and names["d"][0] != first
    assert len(build_report(runs)["groups"]) == 3


def test_config_identity_ignores_only_run_specific_keys():
    base = small_config(0)
    same = small_config(7, prefix="other/", objects="x.yaml")
    assert config_identity(base) == config_identity(same)
    assert config_identity(base) != config_identity(small_config(0, gamma=0.31))


def test_a_run_of_a_shipped_config_gets_its_name(tmp_path):
    config = yaml.safe_load(load_config("uv_edge").to_yaml())
    config["seed"] = 12
    config["lcm"]["prefix"] = "lexlcm555/"
    write_run(tmp_path / "r", summary(12), config=config)
    (run,), _ = load_runs([tmp_path / "r"])
    assert (run.config, run.objects) == ("uv_edge", "shipped")


def test_object_set_names():
    from bullet_world.object_set import DEFAULT_OBJECTS_PATH

    assert object_set_name({"world": {"objects": None}}) == "shipped"
    assert object_set_name({"world": {"objects": ""}}) == "shipped"
    assert object_set_name({"world": {"objects": str(DEFAULT_OBJECTS_PATH)}}) == "shipped"
    assert object_set_name({"world": {"objects": "generated/set_3.yaml"}}) == "set_3"


def test_runs_are_found_recursively_once_and_unfinished_ones_listed(tmp_path):
    write_run(tmp_path / "sweep" / "a" / "seed0", summary(0))
    # a run's learner directory is not searched for runs
    write_run(tmp_path / "sweep" / "a" / "seed0" / "learner" / "odd", summary(50))
    going = tmp_path / "sweep" / "a" / "seed1"
    going.mkdir(parents=True)
    (going / "config.yaml").write_text(yaml.safe_dump(small_config(1)))
    (going / "events.jsonl").write_text("")
    runs, unfinished = load_runs([tmp_path / "sweep", tmp_path / "sweep" / "a" / "seed0"])
    assert [r.seed for r in runs] == [0]
    assert unfinished == [str(going)]
    text = to_markdown(build_report(runs, unfinished))
    assert "unfinished" in text and str(going) in text


# ---------------------------------------------------------------- output

def test_markdown_json_and_plot_are_written(tmp_path):
    write_run(tmp_path / "runs" / "s0", summary(0), sweep={"config": "c", "objects": "o",
                                                            "seed": 0})
    failing = summary(1, modules=5)
    write_run(tmp_path / "runs" / "s1", failing, sweep={"config": "c", "objects": "o",
                                                         "seed": 1})
    runs, unfinished = load_runs([tmp_path / "runs"])
    rep = build_report(runs, unfinished, sources=[str(tmp_path / "runs")])
    written = write_report(rep, tmp_path / "out" / "rep")
    assert [p.name for p in written] == ["rep.md", "rep.json", "rep_fig13.png"]
    assert written[2].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = written[0].read_text()
    # the overview row: 2 runs; modules 1; consistency 2; bijection 2; success 2; all four 1
    assert "| c | o | 2 | 1 | 2 | 2 | 2 | 1 | 0.06 | 0.85 | 0.90 |" in text
    assert "](rep_fig13.png)" in text
    assert "modules: 5 modules for 4 objects" in text
    data = json.loads(written[1].read_text())
    assert data["groups"][0]["all"] == 1
    assert data["thresholds"] == {"consistency_min": 0.9, "success_min": 0.8,
                                  "success_trial": 12, "final_trial": 20}
    assert [r["seed"] for r in data["runs"]] == [0, 1]


def test_the_command_prints_and_writes(tmp_path, capsys):
    write_run(tmp_path / "r0", summary(0))
    assert cli_main(["report", str(tmp_path), "--out", str(tmp_path / "rep")]) == 0
    out = capsys.readouterr().out
    assert out.startswith("# lexlcm report")
    assert (tmp_path / "rep.md").exists() and (tmp_path / "rep.json").exists()
    # default prefix: the first DIR/report
    assert cli_main(["report", str(tmp_path / "r0")]) == 0
    assert (tmp_path / "r0" / "report.md").exists()


# ---------------------------------------------------------------- errors

def broken_summary(tmp_path: Path, text: str) -> Path:
    run = tmp_path / "runs" / "r"
    write_run(run, summary())
    (run / "summary.json").write_text(text)
    return run / "summary.json"


@pytest.mark.parametrize("text, message", [
    ('{"seed": 1,', "not JSON"),
    ("[1, 2]", "expected a JSON object"),
    (json.dumps({k: v for k, v in summary().items() if k != "success"}), "success: missing"),
    (json.dumps(dict(summary(), modules="four")), "modules: expected int"),
    (json.dumps(dict(summary(), success=[{"trial": 0}])), "success[0]: expected trial, mean"),
], ids=["torn", "not-an-object", "no-success", "modules-a-string", "bad-success-entry"])
def test_a_broken_summary_is_one_line_naming_the_file(tmp_path, capsys, text, message):
    path = broken_summary(tmp_path, text)
    with pytest.raises(LexlcmError, match=re.escape(f"{path}: ") + re.escape(message)):
        load_runs([tmp_path / "runs"])
    assert cli_main(["report", str(tmp_path / "runs")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(f"lexlcm report: error: {path}: ")
    assert message in err


def test_a_directory_without_runs_is_an_error(tmp_path, capsys):
    (tmp_path / "empty" / "sub").mkdir(parents=True)
    assert cli_main(["report", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert err == f"lexlcm report: error: {tmp_path / 'empty'}: no run in it " \
                  "(no summary.json below it)\n"
    assert cli_main(["report", str(tmp_path / "missing")]) == 2
    assert "missing: no such directory" in capsys.readouterr().err


def test_a_broken_sweep_tag_names_its_file(tmp_path):
    run = write_run(tmp_path / "r", summary(), sweep={"config": "c", "objects": "o",
                                                       "seed": "zero"})
    with pytest.raises(LexlcmError, match=re.escape(f"{run / 'sweep_run.json'}: seed: expected an integer, got 'zero'")):
        load_runs([tmp_path])


def test_a_run_with_neither_config_nor_tag_names_the_missing_file(tmp_path):
    run = write_run(tmp_path / "r", summary())
    (run / "config.yaml").unlink()
    with pytest.raises(LexlcmError, match=re.escape(f"{run / 'config.yaml'}: cannot read")):
        load_runs([tmp_path])



def test_a_note_says_where_the_runs_came_from(tmp_path):
    write_run(tmp_path / "runs" / "s0", summary(0))
    runs, unfinished = load_runs([tmp_path / "runs"])
    note = "The evaluation sweep of commit abc1234: `lexlcm sweep --preset evaluation`."
    rep = build_report(runs, unfinished, note=note)
    lines = to_markdown(rep).splitlines()
    assert lines[:3] == ["# lexlcm report", "", note]
    assert json.loads(to_json(rep))["note"] == note
    assert to_markdown(build_report(runs, unfinished)).splitlines()[2] != note
