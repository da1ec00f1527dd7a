"""tools/c_decode_check.py: lcm-gen --c code, built with gcc against the wheel's liblcm, decodes
what a Python node published, field for field."""

from __future__ import annotations

import shutil
import subprocess

import pytest
from toolhelpers import PYTHON, REPO, load_tool, write_log

from lexlcm import msgs
from lexlcm.tools.msgtypes import field_lines
from lexlcm.tools.traffic import sample_message


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc on PATH")
def test_c_decodes_every_type_field_for_field(tmp_path):
    proc = subprocess.run([PYTHON, str(REPO / "tools" / "c_decode_check.py"),
                           "--keep", str(tmp_path / "build")],
                          capture_output=True, text=True, timeout=300, cwd=REPO)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # 12 types decoded; the truncated frame refused by C and Python alike
    assert "13 events, 12 decoded by C and Python" in proc.stdout
    assert "1 refused by both" in proc.stdout and "0 mismatches" in proc.stdout
    assert (tmp_path / "build" / "lexlcm_msgs_camera_frame_t.c").exists()  # lcm-gen's own code


def _fake_c_output(events):
    lines = []
    for num, (channel, msg) in enumerate(events):
        data = msg.encode()
        lines.append(f"EVENT\t{num}\t{channel}\t{type(msg).__name__}\t{len(data)}")
        lines += [f"FIELD\t{num}\t{path}={value}" for path, value in field_lines(msg).items()]
    return "\n".join(lines)


def test_compare_reports_a_field_that_differs(tmp_path):
    """Pins that the check can fail: one wrong field in the C output is one mismatch."""
    tool = load_tool("c_decode_check")
    events = [("STEP_RESULT", sample_message(msgs.step_result_t, 2)),
              ("LABEL", sample_message(msgs.label_t, 1))]
    log = write_log(tmp_path / "x.lcmlog",
                    [(1_000 + i, ch, m.encode()) for i, (ch, m) in enumerate(events)])
    good = _fake_c_output(events)
    problems, counts = tool.compare(log, good)
    assert problems == [] and counts["decoded"] == 2
    bad = good.replace("FIELD\t1\tword=box", "FIELD\t1\tword=bix")
    problems, _ = tool.compare(log, bad)
    assert problems == ["event 1 on 'LABEL' label_t.word: Python 'box', C 'bix'"]
