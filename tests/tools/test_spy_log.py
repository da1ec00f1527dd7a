"""``lexlcm spy --log``: the channel figures and --echo of a log file, in log time."""

from __future__ import annotations

import pytest
from toolhelpers import json_lines, run_lexlcm, write_log

from lexlcm import msgs
from lexlcm.tools.traffic import sample_message

T0 = 1_700_000_000_000_000  # log timestamps, microseconds


@pytest.fixture(scope="module")
def made_up_log(tmp_path_factory):
    """2 s of log: CAMERA at exactly 30 Hz, STEP_RESULT at 20 Hz with seq 10 missing and
    one truncated payload, garbage on NOISE, and LCM's self-test."""
    events = []
    for k in range(60):
        events.append((T0 + k * 1_000_000 // 30,
                       "CAMERA", sample_message(msgs.camera_frame_t, k).encode()))
    for k in range(40):
        if k == 10:
            continue
        data = sample_message(msgs.step_result_t, k).encode()
        if k == 20:
            data = data[:-4]  # cut off half of frame_seq
        events.append((T0 + k * 50_000, "STEP_RESULT", data))
    events.append((T0 + 5, "NOISE", b"not an lcm message"))
    events.append((T0 + 7, "LCM_SELF_TEST", b"lcm self test"))
    events.sort(key=lambda e: e[0])
    return write_log(tmp_path_factory.mktemp("spylog") / "made_up.lcmlog", events)


def test_spy_json_on_a_log(made_up_log):
    proc = run_lexlcm("spy", "--log", str(made_up_log), "--json", "--period", "0.5")
    assert proc.returncode == 0, proc.stderr
    records = json_lines(proc.stdout)
    final = {r["channel"]: r for r in records if r["final"]}
    assert sorted(final) == ["CAMERA", "NOISE", "STEP_RESULT"]  # no LCM_SELF_TEST
    cam = final["CAMERA"]
    # 60 frames 1/30 s apart (timestamps rounded down to the microsecond): 30 Hz
    assert (cam["type"], cam["count"], cam["size_max"]) == ("camera_frame_t", 60, 230465)
    assert cam["rate_hz"] == pytest.approx(30.0, rel=1e-4)
    assert cam["jitter_ms"] < 0.01
    assert cam["bandwidth_Bps"] == pytest.approx(30 * 230465, rel=1e-4)
    assert (cam["seq_gaps"], cam["decode_errors"], cam["checked"]) == (0, 0, 60)
    step = final["STEP_RESULT"]
    assert step["count"] == 39
    assert (step["seq_gaps"], step["seq_missing"]) == (1, 1)   # seq 10
    assert step["decode_errors"] == 1                          # the truncated one
    assert final["NOISE"]["type"] == "unknown"
    # periodic records at 0.5, 1.0 and 1.5 s of log time, then the final ones
    times = sorted({r["t"] for r in records if not r["final"]})
    assert times == [0.5, 1.0, 1.5]
    camera_at_1s = [r for r in records if r["t"] == 1.0 and r["channel"] == "CAMERA"]
    assert camera_at_1s[0]["count"] == 30  # frames at 0 .. 29/30 s


def test_spy_table_on_a_log(made_up_log):
    proc = run_lexlcm("spy", "--log", str(made_up_log))
    assert proc.returncode == 0, proc.stderr
    assert "\x1b[" not in proc.stdout  # not a terminal: no ANSI codes
    rows = {line.split()[0]: line.split() for line in proc.stdout.splitlines()[2:]}
    assert rows["CAMERA"][1:4] == ["camera_frame_t", "60", "30.00"]
    assert rows["STEP_RESULT"][-2:] == ["1", "1"]  # GAPS, ERRORS


def test_echo_step_result_from_a_log(made_up_log):
    proc = run_lexlcm("spy", "--log", str(made_up_log), "--echo", "STEP_RESULT", "-n", "1")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("--- STEP_RESULT  step_result_t  #1")
    assert lines[1:3] == ["utime: 1700000000000000", "seq: 0"]
    assert len([line for line in lines if line.startswith("---")]) == 1


def test_echo_camera_json_from_a_log(made_up_log):
    proc = run_lexlcm("spy", "--log", str(made_up_log), "--echo", "CAMERA", "-n", "2", "--json",
                      "--field", "frame_seq,width,encoding")
    assert proc.returncode == 0, proc.stderr
    records = json_lines(proc.stdout)
    assert [r["msg"] for r in records] == [
        {"frame_seq": 0, "width": 320, "encoding": "rgb8"},
        {"frame_seq": 1, "width": 320, "encoding": "rgb8"},
    ]


def test_bad_field_is_one_line_and_exit_2(made_up_log):
    proc = run_lexlcm("spy", "--log", str(made_up_log), "--echo", "CAMERA", "--field", "widht")
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1  # one line, no traceback
    assert "did you mean 'width'" in proc.stderr


def test_missing_log_is_one_line_and_exit_2(tmp_path):
    proc = run_lexlcm("spy", "--log", str(tmp_path / "nope.lcmlog"))
    assert proc.returncode == 2
    assert "cannot read LCM log" in proc.stderr and "Traceback" not in proc.stderr
