"""``lexlcm sweep`` (issue 18): runs at once, a killed sweep resumed, Ray, bad arguments;
and the plain progress lines of ``lexlcm run`` and ``lexlcm sweep`` off a terminal.

The runs are shortened (tests/short_runs.py) and run as real processes over udpm.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

from lexlcm import cli
from lexlcm.config.loader import load_config
from lexlcm.experiment.run import PLAIN_PROGRESS_PERIOD_S, _one_line, _ProgressMonitor
from lexlcm.experiment.sweep import PRESETS, finished_summary, plan
from short_runs import short_run_yaml

SHORT = short_run_yaml()


def write_config(directory: Path) -> Path:
    path = directory / "short.yaml"
    path.write_text(SHORT)
    return path


def sweep_argv(config: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "lexlcm", "sweep", str(config), "--seeds", "0-1",
            "--out", str(out), *extra]


def summaries(out: Path) -> dict[tuple, dict]:
    """(config, objects, seed) -> summary.json without its seconds fields, for every run."""
    found = {}
    for tag_path in sorted(out.glob("*/*/seed*/sweep_run.json")):
        tag = json.loads(tag_path.read_text())
        summary = json.loads((tag_path.parent / "summary.json").read_text())
        found[(tag["config"], tag["objects"], tag["seed"])] = {
            k: v for k, v in summary.items() if not k.endswith("_seconds")}
    return found


def wait_for(condition, what: str, proc: subprocess.Popen, timeout_s: float = 240.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if proc.poll() is not None:
            pytest.fail(f"the sweep exited ({proc.returncode}) before {what}: "
                        f"{proc.stderr.read()}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"no {what} within {timeout_s} s")
        time.sleep(0.1)


@pytest.fixture(scope="module")
def resumed(tmp_path_factory):
    """A sweep of seeds 0-1, one run at a time, killed (SIGKILL) once its first run has
    finished and its second has started, then started again with the same arguments."""
    base = tmp_path_factory.mktemp("resumed")
    config = write_config(base)
    out = base / "out"
    argv = sweep_argv(config, out, "--jobs", "1")
    first = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seed0, seed1 = out / "short/shipped/seed0", out / "short/shipped/seed1"
    wait_for(lambda: finished_summary(seed0) is not None, "a finished first run", first)
    wait_for(lambda: (seed1 / "world.log").exists(), "the second run's processes", first)
    first.kill()
    first.wait(10)
    first.stdout.close()
    first.stderr.close()
    killed = SimpleNamespace(seed0_mtime=(seed0 / "summary.json").stat().st_mtime_ns,
                             seed1_finished=finished_summary(seed1) is not None,
                             sweep_json=json.loads((out / "sweep.json").read_text()))
    second = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    return SimpleNamespace(config=config, out=out, killed=killed, second=second)


@pytest.mark.udpm
def test_a_killed_sweep_resumes_without_running_a_finished_run_again(resumed):
    assert not resumed.killed.seed1_finished, "the sweep was killed after its second run"
    assert [r["status"] for r in resumed.killed.sweep_json["runs"]] == ["done", "pending"]
    assert resumed.second.returncode == 0, resumed.second.stdout + resumed.second.stderr
    out = resumed.out
    seed0 = out / "short/shipped/seed0"
    assert (seed0 / "summary.json").stat().st_mtime_ns == resumed.killed.seed0_mtime
    # only the second run ran again, from an emptied directory (one run.log, one trial log)
    ran = [line for line in resumed.second.stdout.splitlines() if "modules=" in line]
    assert len(ran) == 1 and ran[0].startswith("short/shipped/seed1: ")
    assert finished_summary(out / "short/shipped/seed1") is not None
    events = (out / "short/shipped/seed1/events.jsonl").read_text().splitlines()
    assert sum(json.loads(e)["event"] == "trial" for e in events) == 6  # 4 + 2, not twice
    listing = json.loads((out / "sweep.json").read_text())
    assert listing["total"] == 2 and listing["done"] == 2 and listing["failed"] == 0
    assert {(r["seed"], r["status"], r["dir"]) for r in listing["runs"]} == {
        (0, "done", "short/shipped/seed0"), (1, "done", "short/shipped/seed1")}
    for seed in (0, 1):
        tag = json.loads((out / f"short/shipped/seed{seed}/sweep_run.json").read_text())
        assert tag == {"config": "short", "objects": "shipped", "seed": seed}
    group = json.loads((out / "short/shipped/sweep.json").read_text())
    assert group["success"]["seeds"] == [0, 1]
    assert (out / "short/shipped/sweep_success.png").read_bytes()[:4] == b"\x89PNG"
    # without --plots a sweep's runs write data and no figures
    assert not list(out.glob("short/shipped/seed*/fig*.png"))
    # off a terminal, the sweep's final progress line
    assert "sweep: 2/2 runs done, 0 running, elapsed" in resumed.second.stderr


@pytest.mark.udpm
def test_two_runs_at_once_give_the_summaries_of_each_alone(resumed, tmp_path):
    """--jobs 2 runs the two on one host at once, on the same bus with their own prefixes;
    --jobs 1 (the resumed sweep) ran each alone. The summaries are identical."""
    out = tmp_path / "jobs2"
    proc = subprocess.run(sweep_argv(resumed.config, out, "--jobs", "2"), capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    alone, together = summaries(resumed.out), summaries(out)
    assert set(together) == {("short", "shipped", 0), ("short", "shipped", 1)}
    assert together == alone
    runs = [out / f"short/shipped/seed{s}" for s in (0, 1)]
    prefixes = {yaml.safe_load((r / "config.yaml").read_text())["lcm"]["prefix"] for r in runs}
    assert len(prefixes) == 2 and "" not in prefixes
    started = [(r / "sweep_run.json").stat().st_mtime for r in runs]
    ended = [(r / "summary.json").stat().st_mtime for r in runs]
    assert max(started) < min(ended), "the two runs did not overlap"


@pytest.mark.udpm
def test_a_sweep_on_a_local_ray_cluster_gives_the_local_summaries(resumed, tmp_path):
    """A real Ray cluster of this host's cores (two here), started by the sweep; every run a
    task whose files come back to the driver."""
    out = tmp_path / "ray"
    proc = subprocess.run(sweep_argv(resumed.config, out, "--executor", "ray", "--plots"),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert summaries(out) == summaries(resumed.out)
    run = out / "short/shipped/seed1"
    for name in ("config.yaml", "events.jsonl", "fig13_success.png", "learner.log",
                 "learner/checkpoint/state.json"):
        assert (run / name).is_file(), name
    assert not (run / "test_images.npz").exists()  # not sent back: the config renders it


@pytest.mark.udpm
def test_run_seeds_is_a_sweep_of_one_config_into_seed_directories(resumed, tmp_path):
    out = tmp_path / "seeds"
    proc = subprocess.run([sys.executable, "-m", "lexlcm", "run", str(resumed.config),
                           "--seeds", "1", "--out", str(out)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.startswith("seed1: modules=")
    summary = json.loads((out / "seed1/summary.json").read_text())
    summary = {k: v for k, v in summary.items() if not k.endswith("_seconds")}
    assert summary == summaries(resumed.out)[("short", "shipped", 1)]
    listing = json.loads((out / "sweep.json").read_text())
    assert listing["seeds"] == [1] and listing["success"]["seeds"] == [1]
    assert (out / "sweep_success.png").exists()
    assert (out / "seed1/fig13_success.png").exists()  # lexlcm run draws each run's figures


@pytest.mark.udpm
def test_a_sweep_refuses_to_mix_another_config_into_its_out(resumed, restore_sigterm, capsys):
    code = cli.main(["sweep", str(resumed.config), "--seeds", "0-1", "--out", str(resumed.out),
                     "--set", "experiment.phase3_trials=3"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err
    assert "seed0/config.yaml" in err and "experiment.phase3_trials" in err
    assert "another --out" in err


@pytest.mark.udpm
def test_failed_runs_are_listed_and_the_sweep_exits_1_after_the_others(tmp_path):
    """Runs that cannot open their bus (a bad multicast port) fail at start; the sweep runs
    every run of the grid, lists each with its error and ends with one line, status 1."""
    out = tmp_path / "failing"
    proc = subprocess.run(sweep_argv(write_config(tmp_path), out, "--jobs", "2", "--set",
                                     "lcm.url=udpm://239.255.76.67:70000?ttl=0"),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("lexlcm sweep: error: 2 of 2 runs failed, e.g. short/shipped/seed")
    listing = json.loads((out / "sweep.json").read_text())
    assert listing["failed"] == 2 and listing["done"] == 0
    for run in listing["runs"]:
        assert run["status"] == "failed" and "Bad multicast port" in run["error"]
        assert "lexlcm run: error:" in (out / run["dir"] / "run.log").read_text()


# ---------------------------------------------------------------- without runs
@pytest.fixture
def restore_sigterm():
    """``lexlcm sweep`` takes SIGTERM over; give the test process its own back."""
    before = signal.getsignal(signal.SIGTERM)
    yield
    signal.signal(signal.SIGTERM, before)


BAD_ARGUMENTS = {
    "no seeds": ([], "which seeds?"),
    "bad seeds": (["--seeds", "x"], "--seeds: expected seeds like 0-9"),
    "negative seeds": (["--seeds=-3"], "--seeds: expected seeds like 0-9"),
    "no runs at once": (["--seeds", "0", "--jobs", "0"], "--jobs: expected at least 1"),
    "words for jobs": (["--seeds", "0", "--jobs", "two"], "--jobs: expected a whole number"),
    "missing object file": (["--seeds", "0", "--objects", "nowhere.yaml"],
                            "--objects nowhere.yaml: no such object file"),
    "bad generated seeds": (["--seeds", "0", "--generated", "1-x"], "--generated: expected"),
    "unknown config": (["no_such_config", "--seeds", "0"], "no_such_config: no such file"),
    "a config twice": (["default", "default", "--seeds", "0"],
                       "CONFIG: 'default' is given twice"),
    "a seed twice": (["--seeds", "0,3,0"], "--seeds: 0 is given twice"),
    "an object set twice": (["--seeds", "0", "--objects", "shipped", "shipped"],
                            "--objects: 'shipped' is given twice"),
    "bad override": (["--seeds", "0", "--set", "learner.behavior.gamma=2"],
                     "learner.behavior.gamma"),
    "preset and seeds": (["--preset", "evaluation", "--seeds", "0"],
                         "--preset evaluation: the preset fixes the seeds and object sets: "
                         "drop --seeds"),
    "address without ray": (["--seeds", "0", "--address", "head:6379"],
                            "--address: a cluster's address needs --executor ray"),
    "missing test images": (["--seeds", "0", "--set", "experiment.test_images_file=no.npz"],
                            "--set: experiment.test_images_file: no such file"),
    "a robot's config": (["--seeds", "0", "--set", "run.world=driver"],
                         "--set: run.world: a sweep runs the PyBullet world"),
}


@pytest.mark.parametrize("case", list(BAD_ARGUMENTS))
def test_bad_arguments_are_one_line_and_exit_2(case, tmp_path, capsys, restore_sigterm):
    args, expected = BAD_ARGUMENTS[case]
    code = cli.main(["sweep", *args, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("lexlcm sweep: error: "), err
    assert expected in err
    assert not (tmp_path / "out").exists()  # nothing started


def test_the_ray_executor_without_ray_says_how_to_install_it(tmp_path):
    code = ("import sys; sys.modules['ray'] = None; from lexlcm.cli import main; "
            f"sys.exit(main(['sweep', '--seeds', '0', '--executor', 'ray', '--out', "
            f"{str(tmp_path / 'out')!r}]))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    assert proc.stderr == ("lexlcm sweep: error: --executor ray: the ray executor needs Ray: "
                           "pip install lexlcm[cluster]\n")
    assert not (tmp_path / "out").exists()


def test_a_cluster_address_where_nothing_answers_is_one_line(tmp_path, capsys,
                                                           restore_sigterm):
    import socket

    with socket.socket() as probe:  # a port that was free a moment ago: nothing listens
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    code = cli.main(["sweep", "--seeds", "0", "--executor", "ray", "--address",
                     f"127.0.0.1:{port}", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert err.startswith(f"lexlcm sweep: error: --address 127.0.0.1:{port}: nothing answers")
    assert not (tmp_path / "out").exists()


def test_the_evaluation_preset_is_the_protocols_grid():
    runs = plan(["default"], [], PRESETS["evaluation"])
    grid = [(r.objects.name, r.seed) for r in runs]
    expected = [("shipped", s) for s in range(8000, 8020)] + [
        (f"generated{g}", s) for g in range(8000, 8005) for s in range(8000, 8004)]
    assert grid == expected  # 20 + 5 x 4 = 40 runs
    assert runs[-1].rel == "default/generated8004/seed8003"
    assert {r.config.data["seed"] for r in runs} == set(range(8000, 8020))
    assert all(r.config.data["lcm"]["prefix"] == "" for r in runs)  # run_once picks one each
    development = plan(["default"], [], PRESETS["development"])
    assert len(development) == 50 + 10 * 4
    assert {r.seed for r in development} == set(range(50))
    assert {r.objects.generated_seed for r in development} == {None, *range(10)}


# ---------------------------------------------------------------- progress off a terminal
def test_run_progress_is_a_plain_line_every_few_seconds(fake_clock, capsys):
    """Off a terminal (here: pytest's captured stderr) ``lexlcm run`` prints the caregiver's
    state, the steps and the time elapsed every PLAIN_PROGRESS_PERIOD_S seconds."""
    from lexlcm.msgs import heartbeat_t

    config = load_config(None, ["lcm.url=memq://", "lcm.prefix=progress/"])
    monitor = _ProgressMonitor(config, enabled=True, clock=fake_clock)
    try:
        msg = heartbeat_t()
        msg.node, msg.state = "caregiver", "phase 1 trial 12/60 box modules 3"
        msg.n_counters, msg.counter_names, msg.counter_values = 1, ["progress"], [11]
        monitor.node.publish("HEARTBEAT", msg)
        monitor.poll(0.05)
        assert capsys.readouterr().err == ""  # not yet: no time has passed
        fake_clock.advance(PLAIN_PROGRESS_PERIOD_S - 0.5)
        monitor.poll(0.05)
        assert capsys.readouterr().err == ""
        fake_clock.advance(0.5)
        monitor.poll(0.05)
        # 100 steps: 60 trials of phase 1, 5 x 4 labels, 20 trials of phase 3
        assert capsys.readouterr().err == ("lexlcm run: phase 1 trial 12/60 box modules 3, "
                                           "step 11/100, elapsed 5 s\n")
        fake_clock.advance(3 * 60 + 2)
        monitor.poll(0.05)
        assert capsys.readouterr().err.endswith("elapsed 3 min 07 s\n")
    finally:
        monitor.close()


def test_sweep_progress_is_a_plain_line_every_few_seconds(fake_clock, capsys):
    from lexlcm.experiment import sweep

    meter = sweep.SweepProgress(total=12, done=4, enabled=True, clock=fake_clock)
    meter.update(running=2)
    assert capsys.readouterr().err == ""
    fake_clock.advance(sweep.PLAIN_PROGRESS_PERIOD_S)
    meter.update(running=2, finished=1)
    assert capsys.readouterr().err == "sweep: 5/12 runs done, 2 running, elapsed 10 s\n"
    fake_clock.advance(sweep.PLAIN_PROGRESS_PERIOD_S / 2)
    meter.update(running=1, failed=1)
    assert capsys.readouterr().err == ""
    fake_clock.advance(sweep.PLAIN_PROGRESS_PERIOD_S / 2)
    meter.update(running=1)
    assert capsys.readouterr().err == ("sweep: 5/12 runs done, 1 running, 1 failed, "
                                       "elapsed 20 s\n")
    meter.close()


def test_the_final_line_rounds_its_figures():
    summary = {"modules": 4, "module_consistency": {"ball": 0.9666666, "box": 0.9333333,
                                                    "car": None},
               "hebbian_bijection": True, "success_before": 0.0125, "success_at_12": 0.94751,
               "trials_to_80": 7, "wall_seconds": 53.4567}
    assert _one_line(summary) == ("modules=4 min_consistency=0.93 bijection=True "
                                  "success_before=0.01 success_at_12=0.95 trials_to_80=7 "
                                  "wall=53 s")
    unmeasured = {**summary, "module_consistency": {}, "success_at_12": None,
                  "trials_to_80": None}
    assert "min_consistency=- " in _one_line(unmeasured)
    assert "success_at_12=- trials_to_80=- " in _one_line(unmeasured)


def test_every_run_directory_is_distinct_in_a_grid_of_two_configs(tmp_path):
    other = tmp_path / "other.yaml"
    other.write_text("extends: default\nexperiment: {phase3_trials: 3}\n")
    runs = plan([None, str(other)], [], PRESETS["evaluation"][:1])
    assert len({r.rel for r in runs}) == len(runs) == 40
    assert {r.config_name for r in runs} == {"default", "other"}
    assert {r.config.data["experiment"]["phase3_trials"] for r in runs
            if r.config_name == "other"} == {3}



@pytest.mark.parametrize("jobs, cpus, want", [
    (1, [0, 1], [[0, 1]]),                       # one run at a time: not pinned
    (2, [0, 1], [[0], [1]]),                     # a CPU each
    (3, [0, 1], [[0], [1], [0]]),                # more runs than CPUs: round the CPUs
    (2, [0, 1, 2, 3, 4], [[0, 1], [2, 3]]),      # a share each, the rest left free
    (4, [4, 6, 8, 10], [[4], [6], [8], [10]]),   # the CPUs the sweep may use, in order
], ids=["one-run", "two-on-two", "three-on-two", "two-on-five", "four-on-four"])
def test_runs_at_once_are_spread_over_the_cpus(jobs, cpus, want):
    from lexlcm.experiment.sweep import slot_cpus

    assert [slot_cpus(slot, jobs, cpus) for slot in range(len(want))] == want


def test_the_last_run_of_a_sweep_gets_the_cpus_of_the_slots_that_ended(tmp_path):
    """LocalPool.widen: a run (here a shell with a child) pinned to its slot's CPU is
    moved, with its child, to every CPU of the sweep once it is the only run left."""
    import os

    from lexlcm.experiment.sweep import LocalPool, RunOptions, _descendants

    cpus = sorted(os.sched_getaffinity(0))
    pool = LocalPool(2, RunOptions(restart_dead=False, record=False))
    # pinned before it execs, as LocalPool.start pins a run: its child inherits the pin
    proc = subprocess.Popen(["sh", "-c", "sleep 30 & wait"],
                            preexec_fn=lambda: os.sched_setaffinity(0, cpus[-1:]))
    child = None
    try:
        deadline = time.monotonic() + 10
        while not (children := _descendants(proc.pid)) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert children, "the shell started no child"
        child = children[0]
        assert os.sched_getaffinity(child) == set(cpus[-1:])
        pool.active[proc.pid] = (None, proc, tmp_path / "run.log")
        pool.slots[proc.pid] = 1
        pool.widen()
        assert os.sched_getaffinity(proc.pid) == set(cpus)
        assert os.sched_getaffinity(child) == set(cpus)
        assert pool.slots == {proc.pid: 0}
    finally:
        if child is not None:
            os.kill(child, signal.SIGKILL)
        proc.kill()
        proc.wait()
