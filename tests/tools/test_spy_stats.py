"""The spy's accounting (lexlcm.tools.spy.Spy) and echo formatting, with injected times."""

from __future__ import annotations

import io
import json

import pytest

from lexlcm import msgs
from lexlcm.errors import ConfigError
from lexlcm.tools import spy as spy_module
from lexlcm.tools.spy import Echo, Spy, TablePrinter, format_message_text, render_table
from lexlcm.tools.traffic import sample_message


def _step(seq: int) -> bytes:
    return sample_message(msgs.step_result_t, 0, seq_start=seq).encode()


def _record(spy: Spy, channel: str, now: float) -> dict:
    (record,) = [r for r in spy.snapshot(now, start=0.0) if r["channel"] == channel]
    return record


def test_rate_jitter_and_bandwidth_by_hand():
    spy = Spy()
    for i, t in enumerate([0.0, 0.1, 0.2, 0.4]):
        spy.account("STEP_RESULT", _step(i), t)
    r = _record(spy, "STEP_RESULT", 0.5)
    # intervals 0.1, 0.1, 0.2: rate = 3 intervals / 0.4 s = 7.5 Hz; mean 0.4/3 s;
    # variance = (2 * (1/30)^2 + (1/15)^2) / 3 = (2/900 + 4/900) / 3 = 1/450 s^2,
    # std = 0.047140 s; bandwidth = 3 payloads after the first * 69 B / 0.4 s = 517.5 B/s.
    assert len(_step(0)) == 69  # fingerprint 8 + fields 61
    assert r["rate_hz"] == pytest.approx(7.5)
    assert r["jitter_ms"] == pytest.approx(47.1405, abs=1e-3)
    assert r["bandwidth_Bps"] == pytest.approx(517.5)
    assert (r["count"], r["size_mean"], r["size_max"], r["bytes"]) == (4, 69.0, 69, 276)
    assert r["age_s"] == pytest.approx(0.1)
    assert (r["type"], r["seq_field"]) == ("step_result_t", "seq")


def test_single_message_has_no_rate():
    spy = Spy()
    spy.account("ACTION", sample_message(msgs.action_t, 0).encode(), 1.0)
    r = _record(spy, "ACTION", 1.0)
    assert (r["count"], r["rate_hz"], r["jitter_ms"], r["bandwidth_Bps"]) == (1, None, None, None)


def test_window_forgets_old_arrivals_but_not_the_count():
    spy = Spy(window_s=1.0)
    for i in range(10):          # 10 Hz for one second
        spy.account("A", _step(i), i * 0.1)
    for i in range(3):           # then 2 Hz, two seconds later
        spy.account("A", _step(10 + i), 3.0 + i * 0.5)
    r = _record(spy, "A", 4.0)
    # window [3.0, 4.0] holds 3.0, 3.5, 4.0: 2 intervals over 1 s
    assert r["rate_hz"] == pytest.approx(2.0)
    assert r["count"] == 13
    stale = _record(spy, "A", 10.0)  # nothing in the last second: rate 0, large age
    assert stale["rate_hz"] == 0.0 and stale["age_s"] == pytest.approx(6.0)


def test_sequence_gaps_repeats_and_resets():
    spy = Spy()
    for t, seq in enumerate([0, 1, 2, 5, 5, 9, 3, 4]):
        spy.account("STEP_RESULT", _step(seq), float(t))
    r = _record(spy, "STEP_RESULT", 10.0)
    # 2 -> 5 misses 3, 4; 5 -> 5 repeats; 5 -> 9 misses 6, 7, 8; 9 -> 3 goes back
    assert (r["seq_gaps"], r["seq_missing"], r["seq_repeats"], r["seq_resets"]) == (2, 5, 1, 1)


def test_heartbeat_seq_counts_per_node():
    spy = Spy()
    for i in range(4):
        for node in ("world", "learner"):
            hb = sample_message(msgs.heartbeat_t, i)
            hb.node = node
            spy.account("HEARTBEAT", hb.encode(), float(i))
    r = _record(spy, "HEARTBEAT", 5.0)
    assert r["count"] == 8
    assert (r["seq_gaps"], r["seq_repeats"], r["seq_resets"]) == (0, 0, 0)


def test_decode_errors_are_found_by_the_deferred_check():
    spy = Spy()
    good = sample_message(msgs.camera_frame_t, 0).encode()
    spy.account("CAMERA", good, 0.0)
    spy.account("CAMERA", good[:-10], 0.1)         # truncated frame
    spy.account("CAMERA", good + b"\x00", 0.2)     # trailing byte
    before = _record(spy, "CAMERA", 0.3)
    assert (before["count"], before["checked"], before["decode_errors"]) == (3, 0, 0)
    assert spy.check_pending(None) == 3
    after = _record(spy, "CAMERA", 0.3)
    assert (after["checked"], after["decode_errors"]) == (3, 2)
    assert "trailing" in after["last_error"]
    # the seq was read from the raw bytes of all three (same frame_seq twice more)
    assert after["seq_repeats"] == 2


def test_full_backlog_counts_unchecked_and_keeps_counting(monkeypatch):
    """Pins the promise that decode checks never cost counted messages."""
    monkeypatch.setattr(spy_module, "MAX_PENDING_MESSAGES", 2)
    spy = Spy()
    for i in range(5):
        spy.account("ACTION", sample_message(msgs.action_t, i).encode(), i * 0.1)
    spy.check_pending(None)
    r = _record(spy, "ACTION", 1.0)
    assert (r["count"], r["checked"], r["unchecked"], r["seq_gaps"]) == (5, 2, 3, 0)


def test_unknown_payloads_self_test_and_mixed_channels():
    spy = Spy()
    spy.account("LCM_SELF_TEST", b"lcm self test", 0.0)
    spy.account("GARBAGE", b"\x01\x02\x03", 0.0)
    spy.account("MIXED", sample_message(msgs.action_t, 0).encode(), 0.0)
    spy.account("MIXED", sample_message(msgs.action_t, 1).encode(), 0.1)
    spy.account("MIXED", sample_message(msgs.label_t, 0).encode(), 0.2)
    records = {r["channel"]: r for r in spy.snapshot(1.0, start=0.0)}
    assert sorted(records) == ["GARBAGE", "MIXED"]
    assert records["GARBAGE"]["type"] == "unknown"
    assert records["GARBAGE"]["fingerprint"] == "010203"
    assert records["MIXED"]["type"] == "action_t"
    assert records["MIXED"]["types"] == {"action_t": 2, "label_t": 1}


def test_snapshot_records_are_json_and_marked_final():
    spy = Spy()
    spy.account("ACTION", sample_message(msgs.action_t, 0).encode(), 2.0)
    (r,) = spy.snapshot(3.0, start=1.0, final=True)
    assert json.loads(json.dumps(r)) == r
    assert (r["t"], r["final"]) == (2.0, True)


def test_table_and_in_place_refresh():
    spy = Spy()
    for i in range(3):
        spy.account("CAMERA", sample_message(msgs.camera_frame_t, i).encode(), i / 30)
    lines = render_table(spy.snapshot(0.1, start=0.0), title="t")
    assert lines[1].split()[:3] == ["CHANNEL", "TYPE", "COUNT"]
    assert lines[2].split()[:4] == ["CAMERA", "camera_frame_t", "3", "30.00"]
    out = io.StringIO()
    printer = TablePrinter(out, in_place=True)
    printer.show(["a", "b"])
    printer.show(["c", "d"])
    # second show: cursor 2 lines up, clear to end of screen, then the new table
    assert out.getvalue() == "a\nb\n\x1b[2F\x1b[Jc\nd\n"


# ---------------------------------------------------------------------- echo


def test_echo_text_of_a_step_result():
    out = io.StringIO()
    echo = Echo("STEP_RESULT", out=out, limit=1)
    echo("STEP_RESULT", sample_message(msgs.step_result_t, 4, seq_start=10).encode(), 0.0)
    echo("STEP_RESULT", sample_message(msgs.step_result_t, 5).encode(), 0.1)  # past -n 1
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("--- STEP_RESULT  step_result_t  #1")
    assert "seq: 14" in lines and "reward: 1.0" in lines and "trial_done: true" in lines
    assert echo.done and sum(line.startswith("---") for line in lines) == 1


def test_echo_summarises_frames_and_long_arrays_and_indents_nested():
    frame_lines = format_message_text(sample_message(msgs.camera_frame_t, 0))
    assert "data: <230400 bytes: 320x240 rgb8>" in frame_lines
    status = sample_message(msgs.learner_status_t, 3)  # 4 labels: 12 Hebbian weights
    text = format_message_text(status)
    (weights,) = [line for line in text if line.startswith("hebbian_weights:")]
    assert weights == ("hebbian_weights: [0.0, 0.125, 0.25, 0.375, ..., 1.25, 1.375] "
                       "(12 items)")
    query = format_message_text(sample_message(msgs.label_query_t, 0))
    assert "frame:" in query and "  width: 64" in query and "  data: <9216 bytes: 64x48 rgb8>" in query


def test_echo_json_with_fields():
    out = io.StringIO()
    echo = Echo("LABEL_QUERY", fields=["frame.width", "query_id", "frame.data"], as_json=True,
                out=out)
    echo("LABEL_QUERY", sample_message(msgs.label_query_t, 2, seq_start=7).encode(), 0.0)
    record = json.loads(out.getvalue())
    assert record["type"] == "label_query_t"
    assert record["msg"]["frame.width"] == 64 and record["msg"]["query_id"] == 9
    assert record["msg"]["frame.data"]["bytes"] == 64 * 48 * 3


def test_echo_unknown_field_suggests_the_nearest():
    echo = Echo("LABEL", fields=["wrod"], out=io.StringIO())
    with pytest.raises(ConfigError, match="did you mean 'word'"):
        echo("LABEL", sample_message(msgs.label_t, 0).encode(), 0.0)


def test_echo_reports_undecodable_and_unknown_payloads():
    out = io.StringIO()
    echo = Echo("X", out=out)
    echo("X", sample_message(msgs.label_t, 0).encode()[:-3], 0.0)
    echo("X", b"\xff" * 12, 0.1)
    text = out.getvalue()
    assert "decode error: truncated" in text
    assert "unknown type (fingerprint ffffffffffffffff)" in text
