"""``lexlcm spy`` on a live bus: a child process publishes every type over real udpm.

Each test has its own multicast port, so that it never sees another test's traffic.
"""

from __future__ import annotations

import signal

import pytest
from toolhelpers import Listener, Publisher, json_lines, udpm_url

from lexlcm.tools.traffic import DEFAULT_RATES, channel_types

pytestmark = pytest.mark.udpm

#: Burst length of the publisher; spy listens for SPY_S, started before the burst.
BURST_S = 2.0
SPY_S = 3.0


def test_spy_json_counts_every_channel_type_count_and_rate(children):
    url = udpm_url(7690)
    publisher = Publisher(url, duration_s=BURST_S)  # every protocol channel, DEFAULT_RATES
    children.append(publisher)
    spy = Listener("spy", "--url", url, "--json", "--duration", str(SPY_S), "--period", "1",
                   ready_text="listening on")
    children.append(spy)
    publisher.go()
    sent = publisher.result()
    out, _ = spy.finish()
    records = json_lines(out)
    final = {r["channel"]: r for r in records if r["final"]}
    assert sorted(final) == sorted(DEFAULT_RATES)  # LCM_SELF_TEST is not a channel
    types = channel_types()
    for channel, hz in DEFAULT_RATES.items():
        r = final[channel]
        assert r["type"] == types[channel].__name__, channel
        # Loopback multicast with a 2 MB receive buffer loses nothing at ~8 MB/s, and the
        # spy's handler only counts (the deep LCM queue holds 10 000): counts are exact.
        assert r["count"] == sent["sent"][channel] == round(BURST_S * hz), channel
        # The publisher follows an absolute schedule, so the mean interval is 1/hz; the
        # rate's error is the jitter of the first and last arrival over the burst: tens
        # of ms on a loaded 2-core machine over >= 0.8 s, hence 10 %. Rates run up to
        # now: take the last report made while the burst was still arriving; the final
        # one, after a second of silence, is lower.
        during = [p for p in records if p["channel"] == channel and not p["final"]
                  and 0.4 * r["count"] <= p["count"] < r["count"]]
        assert during, channel
        assert during[-1]["rate_hz"] == pytest.approx(hz, rel=0.10), channel
        assert r["rate_hz"] < hz, channel
        assert (r["seq_gaps"], r["seq_resets"], r["decode_errors"], r["unchecked"]) == \
            (0, 0, 0, 0), channel
        assert r["checked"] == r["count"], channel
    camera = final["CAMERA"]
    assert camera["size_max"] == 230465  # 320x240 rgb8 + header
    camera_during = [p for p in records if p["channel"] == "CAMERA" and not p["final"]
                     and 0.4 * camera["count"] <= p["count"] < camera["count"]]
    assert camera_during[-1]["bandwidth_Bps"] == pytest.approx(30 * 230465, rel=0.10)


@pytest.mark.parametrize("channel, expected_lines", [
    ("STEP_RESULT", ["seq: ", "reward: ", "trial_done: ", "frame_seq: "]),
    ("CAMERA", ["width: 320", "height: 240", 'encoding: "rgb8"',
                "data: <230400 bytes: 320x240 rgb8>"]),
], ids=["step_result", "camera"])
def test_spy_echo_one_message_live(children, channel, expected_lines):
    url = udpm_url(7691)
    publisher = Publisher(url, duration_s=5.0, rates="CAMERA=30,STEP_RESULT=20,HEARTBEAT=10")
    children.append(publisher)
    spy = Listener("spy", "--url", url, "--echo", channel, "-n", "1", "--duration", "10",
                   ready_text="listening on")
    children.append(spy)
    publisher.go()
    out, _ = spy.finish()
    lines = out.splitlines()
    assert lines[0].startswith(f"--- {channel}  {channel_types()[channel].__name__}  #1")
    for expected in expected_lines:
        assert any(line.startswith(expected) for line in lines), (expected, out)
    assert sum(line.startswith("---") for line in lines) == 1  # -n 1


def test_spy_stops_on_sigint_with_a_final_report(children):
    url = udpm_url(7699)
    publisher = Publisher(url, duration_s=0.5, rates="LABEL=10")
    children.append(publisher)
    spy = Listener("spy", "--url", url, "--json", ready_text="listening on")  # no --duration
    children.append(spy)
    publisher.go()
    publisher.result()
    spy.proc.send_signal(signal.SIGINT)
    out, _ = spy.finish()
    final = [r for r in json_lines(out) if r["final"]]
    assert [(r["channel"], r["count"], r["type"]) for r in final] == [("LABEL", 5, "label_t")]
