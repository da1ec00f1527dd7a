"""Regressions of ``lexlcm spy`` and ``lexlcm replay`` met by a new user (issue 20, items 1-6).

Each test's docstring names the failure it pins.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest
from toolhelpers import (
    REPO,
    Listener,
    Publisher,
    child_env,
    json_lines,
    lexlcm_cmd,
    run_lexlcm,
    udpm_url,
    write_log,
)

from lexlcm import msgs
from lexlcm.tools.spy import Spy, format_message_text, render_table
from lexlcm.tools.traffic import sample_message

T0 = 1_700_000_000_000_000  # log timestamps, microseconds
RUN = "lexlcm8652/"         # a run prefix as `lexlcm run` gives one


def _step(seq: int) -> bytes:
    return sample_message(msgs.step_result_t, 0, seq_start=seq).encode()


# ---------------------------------------------------------------------- 1: every payload checked

def test_every_large_payload_of_a_log_is_checked(tmp_path):
    """Pins: `spy --log` on a log of large messages left most payloads unchecked (the bounded
    live backlog of 64 MB filled up), so ERRORS read `0?` and the JSON said `unchecked`."""
    frame = sample_message(msgs.camera_frame_t, 0).encode()  # 230 465 bytes
    events = [(T0 + k * 33_333, RUN + "CAMERA", frame) for k in range(400)]  # 92 MB
    log = write_log(tmp_path / "big.lcmlog", events)
    proc = run_lexlcm("spy", "--log", str(log), "--json")
    assert proc.returncode == 0, proc.stderr
    (final,) = [r for r in json_lines(proc.stdout) if r["final"]]
    assert (final["count"], final["checked"], final["unchecked"]) == (400, 400, 0)
    table = run_lexlcm("spy", "--log", str(log))
    row = table.stdout.splitlines()[2].split()
    assert row[-1] == "0"  # ERRORS: checked, none; not "0?"


# ---------------------------------------------------------------------- 2: --field live

@pytest.mark.udpm
def test_misspelt_field_on_the_live_bus_is_one_line_and_exit_2(children):
    """Pins: a misspelt --field on the live bus printed a traceback from inside the handler
    and exited 0 (on --log the same mistake was already a clean error)."""
    url = udpm_url(7680)
    publisher = Publisher(url, duration_s=4.0, rates="CAMERA=10")
    children.append(publisher)
    spy = subprocess.Popen(lexlcm_cmd("spy", "--url", url, "--echo", "CAMERA", "--field",
                                      "widht", "--duration", "8"),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           env=child_env(), cwd=REPO)
    try:
        assert "listening on" in spy.stderr.readline()
        publisher.go()
        _, err = spy.communicate(timeout=30)
    finally:
        if spy.poll() is None:
            spy.kill()
    assert spy.returncode == 2, err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert "did you mean 'width'" in err


# ---------------------------------------------------------------------- 3: closed pipe

@pytest.mark.udpm
def test_echo_into_head_ends_when_head_exits(children):
    """Pins: `lexlcm spy --echo CAMERA | head -3` never exited (a BrokenPipeError in the
    handler, logged and ignored on every frame)."""
    url = udpm_url(7681)
    publisher = Publisher(url, duration_s=20.0, rates="CAMERA=20")
    children.append(publisher)
    spy = subprocess.Popen(lexlcm_cmd("spy", "--url", url, "--echo", "CAMERA"),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=child_env(),
                           cwd=REPO)
    try:
        assert b"listening on" in spy.stderr.readline()
        publisher.go()
        head = [spy.stdout.readline() for _ in range(3)]  # what `head -3` reads
        spy.stdout.close()                                 # and then head exits
        t0 = time.monotonic()
        rc = spy.wait(timeout=15)
        waited = time.monotonic() - t0
        err = spy.stderr.read().decode()
    finally:
        if spy.poll() is None:
            spy.kill()
            spy.wait()
    assert head[0].startswith(b"--- CAMERA")
    assert rc == 0, err
    assert waited < 15
    assert "Traceback" not in err and "BrokenPipe" not in err


def test_table_into_a_closed_pipe_is_quiet(tmp_path):
    """A log's table into `head -1`: the command ends with status 0 and nothing on stderr
    (the behaviour `--json | head` always had, which the live echo now shares)."""
    events = [(T0 + k * 1000, f"CH{k:04d}", _step(k)) for k in range(3000)]  # > a pipe's 64 kB
    log = write_log(tmp_path / "many.lcmlog", events)
    proc = subprocess.run(f"{' '.join(lexlcm_cmd('spy', '--log', str(log)))} | head -1",
                          shell=True, capture_output=True, text=True, env=child_env(), cwd=REPO,
                          timeout=60)
    assert proc.stdout.startswith("lexlcm spy")
    assert proc.stderr == ""


# ---------------------------------------------------------------------- 4: rates up to now

def test_a_silent_channel_rate_falls_to_zero():
    """Pins: rates were measured between the first and last message of the window, not up
    to now: a channel silent for 4.9 s of a 5 s window still showed its old 21 Hz."""
    spy = Spy(window_s=5.0)
    for k in range(210):                       # 21 Hz for 10 s: last arrival at 209/21 s
        spy.account("HEARTBEAT", _step(k), k / 21)
    last = 209 / 21
    (live,) = spy.snapshot(last, start=0.0)
    assert live["rate_hz"] == pytest.approx(21.0)
    (silent,) = spy.snapshot(last + 4.9, start=0.0)
    # the window [last - 0.1, last + 4.9] holds the arrivals at 207/21, 208/21, 209/21:
    # 2 intervals of 1/21 s, plus the silence beyond one mean interval, 4.9 - 1/21 s:
    # rate = 2 / (2/21 + 4.9 - 1/21) = 2 / 4.947619 = 0.40424 Hz
    assert silent["rate_hz"] == pytest.approx(2 / (2 / 21 + 4.9 - 1 / 21), rel=1e-4)
    (gone,) = spy.snapshot(last + 5.1, start=0.0)
    assert gone["rate_hz"] == 0.0 and gone["count"] == 210


def test_a_burst_then_silence_is_not_a_high_rate():
    """Pins: after a replay at full speed ended, HEARTBEAT read 252.91 Hz for as long as the
    burst stayed in the window."""
    spy = Spy(window_s=5.0)
    for k in range(100):                        # 100 messages within 0.1 s
        spy.account("HEARTBEAT", _step(k), k * 0.001)
    (r,) = spy.snapshot(3.0, start=0.0)
    # 99 intervals over 0.099 s plus 3.0 - 0.099 - 0.001 s of silence = 3.0 - 0.001 s
    assert r["rate_hz"] == pytest.approx(99 / 2.999, rel=1e-4)


def test_window_option_sets_the_window(tmp_path):
    """`--window S`: the rate of a log's 10 Hz then 2 Hz channel over the last 1 s or 10 s."""
    events = [(T0 + k * 100_000, "A", _step(k)) for k in range(50)]              # 10 Hz, 0-4.9 s
    events += [(T0 + 5_000_000 + k * 500_000, "A", _step(50 + k)) for k in range(11)]  # 2 Hz
    log = write_log(tmp_path / "w.lcmlog", events)

    def final_rate(*extra: str) -> float:
        proc = run_lexlcm("spy", "--log", str(log), "--json", *extra)
        assert proc.returncode == 0, proc.stderr
        (final,) = [r for r in json_lines(proc.stdout) if r["final"]]
        return final["rate_hz"]

    # window 1 s ending at 10.0 s: arrivals 9.0, 9.5, 10.0: 2 intervals over 1 s
    assert final_rate("--window", "1") == pytest.approx(2.0)
    # window 10 s: arrivals from 0.0 to 10.0 s, 60 intervals over 10 s
    assert final_rate("--window", "10") == pytest.approx(6.0)
    bad = run_lexlcm("spy", "--log", str(log), "--window", "0")
    assert bad.returncode == 2 and "--window" in bad.stderr


# ---------------------------------------------------------------------- 5: run prefixes

@pytest.fixture
def run_log(tmp_path) -> Path:
    """A log as `lexlcm run --record` writes it: every channel under one run prefix."""
    events = []
    for k in range(20):
        events.append((T0 + k * 50_000, RUN + "STEP_RESULT", _step(k)))
        events.append((T0 + k * 50_000 + 10, RUN + "HEARTBEAT",
                       sample_message(msgs.heartbeat_t, k).encode()))
    return write_log(tmp_path / "run.lcmlog", events)


def test_echo_finds_the_runs_channel_in_a_log(run_log):
    """Pins: the README's `spy --echo STEP_RESULT -n 1` matched nothing in a run's traffic."""
    proc = run_lexlcm("spy", "--log", str(run_log), "--echo", "STEP_RESULT", "-n", "1")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"--- {RUN}STEP_RESULT  step_result_t  #1")
    explicit = run_lexlcm("spy", "--log", str(run_log), "--echo", "STEP_RESULT", "-n", "1",
                          "--prefix", RUN)
    assert explicit.stdout == proc.stdout


def test_no_match_says_did_you_mean(tmp_path):
    """Two runs in one log: no auto-detection; the error names both prefixed channels."""
    events = [(T0 + k, p + "STEP_RESULT", _step(k)) for k, p in enumerate(["r1/", "r2/"])]
    log = write_log(tmp_path / "two.lcmlog", events)
    proc = run_lexlcm("spy", "--log", str(log), "--echo", "STEP_RESULT")
    assert proc.returncode == 2
    assert "no channel matches STEP_RESULT; did you mean r1/STEP_RESULT or r2/STEP_RESULT?" \
        in proc.stderr
    wrong = run_lexlcm("spy", "--log", str(log), "--echo", "STEP_RESULT", "--prefix", "r3/")
    assert wrong.returncode == 2 and "no channel matches r3/STEP_RESULT" in wrong.stderr


@pytest.mark.udpm
def test_live_echo_detects_the_run_prefix(children):
    """Pins: `spy --echo STEP_RESULT` against `lexlcm run` traffic waited forever, silently."""
    url = udpm_url(7682)
    publisher = Publisher(url, duration_s=4.0, rates="STEP_RESULT=20,HEARTBEAT=5", prefix=RUN)
    children.append(publisher)
    spy = Listener("spy", "--url", url, "--echo", "STEP_RESULT", "-n", "1", "--duration", "10",
                   ready_text="listening on")
    children.append(spy)
    publisher.go()
    out, err = spy.finish()
    assert out.startswith(f"--- {RUN}STEP_RESULT  step_result_t  #1"), (out, err)
    assert f"echoing {RUN}STEP_RESULT" in err


@pytest.mark.udpm
def test_live_echo_of_a_missing_channel_gives_a_hint(children):
    """Nothing on the bus is called LABEL: after a few seconds the echo says what there is."""
    url = udpm_url(7683)
    publisher = Publisher(url, duration_s=6.0, rates="STEP_RESULT=20", prefix=RUN)
    children.append(publisher)
    spy = Listener("spy", "--url", url, "--echo", "STEP_RSULT", "--duration", "5",
                   ready_text="listening on")
    children.append(spy)
    publisher.go()
    out, err = spy.finish()
    assert out == ""
    assert "no channel matches STEP_RSULT yet" in err and f"{RUN}STEP_RESULT" in err


def test_replay_of_protocol_channels_finds_the_runs_prefix(run_log, tmp_path):
    """Pins: `replay --channels CAMERA` on a run's log said `published 0 events`, exit 0."""
    proc = run_lexlcm("replay", str(run_log), "--channels", "STEP_RESULT", "--speed", "0",
                      "--url", "memq://")
    assert proc.returncode == 0, proc.stderr
    assert "published 20 events" in proc.stderr and "20 filtered out" in proc.stderr
    missing = run_lexlcm("replay", str(run_log), "--channels", "CAMERA", "--url", "memq://")
    assert missing.returncode == 2
    assert "no channel of" in missing.stderr and f"matches {RUN}CAMERA" in missing.stderr


def test_spy_channels_regex_filters_under_the_prefix(run_log):
    """`spy --channels REGEX`: the table holds only the channels the regex names."""
    proc = run_lexlcm("spy", "--log", str(run_log), "--json", "--channels", "HEART.*")
    assert proc.returncode == 0, proc.stderr
    final = [r["channel"] for r in json_lines(proc.stdout) if r["final"]]
    assert final == [RUN + "HEARTBEAT"]


# ---------------------------------------------------------------------- 6: table and echo text

def test_table_keeps_age_gaps_errors_at_80_columns():
    """Pins: at 80 columns the table's rows were cut, losing AGE, GAPS and ERRORS."""
    spy = Spy()
    for k in range(30):
        spy.account(RUN + "LEARNER_STATUS", sample_message(msgs.learner_status_t, k).encode(),
                    k * 0.1)
        spy.account(RUN + "CAMERA", sample_message(msgs.camera_frame_t, k).encode(), k * 0.1)
    lines = render_table(spy.snapshot(3.0, start=0.0), title="t", width=80)
    assert all(len(line) <= 80 for line in lines), lines
    assert lines[1].split()[-4:] == ["AGE", "s", "GAPS", "ERRORS"]
    assert all(len(row.split()) == len(lines[2].split()) for row in lines[2:])
    assert f"prefix {RUN}" in lines[0]
    assert lines[2].split()[0] == "CAMERA"  # the run prefix is in the title, not every row
    wide = render_table(spy.snapshot(3.0, start=0.0), title="t")
    assert "JITTER" in wide[1] and "SIZE" in wide[1]


def test_spy_on_a_file_that_is_no_log_is_an_error(tmp_path):
    """Pins: `spy --log README.md` showed an empty table and exited 0."""
    proc = run_lexlcm("spy", "--log", str(REPO / "README.md"))
    assert proc.returncode == 2
    assert "README.md: not an LCM log" in proc.stderr and "Traceback" not in proc.stderr
    empty = tmp_path / "empty.lcmlog"
    empty.write_bytes(b"")
    assert run_lexlcm("spy", "--log", str(empty)).returncode == 0  # an empty log is a log


def test_heartbeat_counters_print_as_name_value_pairs():
    """Pins: HEARTBEAT counters printed as two parallel arrays."""
    text = format_message_text(sample_message(msgs.heartbeat_t, 3))
    assert "counters: (3 items)" in text
    assert "  CAMERA:received: 30" in text and "  CAMERA:delivered: 29" in text
    assert "  ACTION:published: 3" in text
    assert not any(line.startswith(("counter_names", "counter_values")) for line in text)


def test_enums_print_their_names():
    """Pins: enums printed as integers."""
    step = format_message_text(sample_message(msgs.step_result_t, 4))
    assert "action: CIRCLE_CW (1)" in step         # 4 % 3 = 1
    assert "status: STATUS_OK (0)" in step
    assert "done_reason: REASON_KICKS_DONE (1)" in step
    event = format_message_text(sample_message(msgs.trial_event_t, 0))
    assert "event: END (2)" in event and "reason: REASON_KICKS_DONE (1)" in event
    control = format_message_text(sample_message(msgs.world_control_t, 0))
    assert "command: START_TRIAL (1)" in control


def test_enum_names_with_field_paths_too():
    """`--echo TRIAL_EVENT --field event,reason` names the constants as the full echo does."""
    import io

    from lexlcm.tools.spy import Echo

    out = io.StringIO()
    echo = Echo("TRIAL_EVENT", fields=["event,reason"], out=out)
    echo("TRIAL_EVENT", sample_message(msgs.trial_event_t, 0).encode(), 0.0)
    assert out.getvalue().splitlines()[1:] == ["event: END (2)", "reason: REASON_KICKS_DONE (1)"]


def test_every_command_into_a_closed_pipe_is_quiet(tmp_path):
    """`lexlcm log info FILE | head -1`: lexlcm.cli turns a closed stdout into a quiet exit 0
    for every command, not only spy."""
    events = [(T0 + k * 1000, f"CH{k:04d}", _step(k)) for k in range(3000)]  # > a pipe's 64 kB
    log = write_log(tmp_path / "many.lcmlog", events)
    proc = subprocess.run(f"{' '.join(lexlcm_cmd('log', 'info', str(log)))} | head -1; "
                          f"exit ${{PIPESTATUS[0]}}", shell=True, executable="/bin/bash",
                          capture_output=True, text=True, env=child_env(), cwd=REPO, timeout=60)
    assert proc.stdout.startswith("Files:")
    assert proc.stderr == ""
    assert proc.returncode == 0
