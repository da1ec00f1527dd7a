"""The bus tools on a real recorded run: a shortened `lexlcm run --record` (issue 20).

The README's examples name protocol channels (``STEP_RESULT``); a run puts them
under a prefix of its own (``lexlcm<pid>/``). Each tool must find them.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from short_runs import short_run_yaml
from toolhelpers import REPO, child_env, json_lines, run_lexlcm

pytestmark = pytest.mark.udpm

#: The shortened experiment (tests/short_runs.py), on a multicast port of its own.
TINY_ON_ITS_PORT = short_run_yaml() + ('lcm:\n  url: "udpm://239.255.76.67:{port}?ttl=0&'
                                     'recv_buf_size=2097152"\n')


def _recorded_run(tmp: Path, port: int, *extra: str) -> Path:
    config = tmp / "tiny.yaml"
    config.write_text(TINY_ON_ITS_PORT.format(port=port))
    proc = subprocess.run([sys.executable, "-m", "lexlcm", "run", str(config), "--out",
                           str(tmp / "run"), "--quiet", *extra],
                          capture_output=True, text=True, timeout=300, env=child_env(), cwd=REPO)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return tmp / "run" / "run.lcmlog"


@pytest.fixture(scope="module")
def run_log(tmp_path_factory) -> Path:
    return _recorded_run(tmp_path_factory.mktemp("recorded"), 7686, "--record")


def _info(log: Path) -> dict:
    proc = run_lexlcm("log", "info", str(log), "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_record_keeps_the_evaluation_images_out(run_log, tmp_path):
    """`--record` leaves out the label queries that carry pixels (the first evaluation's);
    the later evaluations' batch queries, digests only, are kept; `--record-all` keeps all."""
    info = _info(run_log)
    (prefix,) = {name.rpartition("/")[0] + "/" for name in info["channels"]}
    assert prefix + "LABEL_QUERY" not in info["channels"]  # each one carried an image
    batches = info["channels"][prefix + "LABEL_BATCH_QUERY"]
    assert batches["count"] > 0
    assert batches["bytes"] / batches["count"] < 1000  # digests only, no 230 kB images
    assert info["channels"][prefix + "LABEL_ANSWER"]["count"] > 0
    recorder_log = (run_log.parent / "recorder.log").read_text()
    assert "larger than 65536 bytes left out" in recorder_log
    full = _info(_recorded_run(tmp_path, 7687, "--record-all"))
    (full_prefix,) = {name.rpartition("/")[0] + "/" for name in full["channels"]}
    full_queries = full["channels"][full_prefix + "LABEL_QUERY"]
    # the first evaluation sends each of its test images once, with pixels
    assert full_queries["bytes"] / full_queries["count"] > 100_000
    assert full["channels"][full_prefix + "LABEL_BATCH_QUERY"]["count"] == batches["count"]


def test_readme_echo_and_replay_find_the_runs_channels(run_log):
    """`spy --echo STEP_RESULT -n 1` and `replay --channels CAMERA` on a run's log."""
    echo = run_lexlcm("spy", "--log", str(run_log), "--echo", "STEP_RESULT", "-n", "1")
    assert echo.returncode == 0, echo.stderr
    assert echo.stdout.startswith("--- lexlcm") and "STEP_RESULT  step_result_t  #1" in echo.stdout
    assert "status: STATUS_OK (0)" in echo.stdout
    frames = _info(run_log)
    cameras = [c for name, c in frames["channels"].items() if name.endswith("/CAMERA")]
    replay = run_lexlcm("replay", str(run_log), "--channels", "CAMERA", "--speed", "0",
                        "--url", "memq://")
    assert replay.returncode == 0, replay.stderr
    assert f"published {cameras[0]['count']} events" in replay.stderr


def test_nodes_and_frames_of_a_run(run_log, tmp_path):
    nodes = run_lexlcm("spy", "--log", str(run_log), "--nodes", "--json")
    assert nodes.returncode == 0, nodes.stderr
    names = sorted(r["node"] for r in json_lines(nodes.stdout) if r["final"])
    assert names == ["caregiver", "learner", "world"]
    frames = run_lexlcm("log", "frames", str(run_log), "--out", str(tmp_path / "png"), "-n", "2")
    assert frames.returncode == 0, frames.stderr
    assert len(list((tmp_path / "png").glob("*CAMERA_*.png"))) == 2
