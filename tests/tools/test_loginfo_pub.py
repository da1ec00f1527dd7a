"""``lexlcm log info``, ``lexlcm log frames``, ``lexlcm pub``, ``lexlcm spy --nodes`` and
``lexlcm record --max-size`` (issue 20, items 7, 8 and 11)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from toolhelpers import Listener, Publisher, json_lines, read_log, run_lexlcm, udpm_url, write_log

from lexlcm import msgs
from lexlcm.bus.conversions import image_from_msg, query_to_msg
from lexlcm.errors import ConfigError
from lexlcm.tools.pub import build_message, message_type
from lexlcm.tools.traffic import sample_message

T0 = 1_700_000_000_000_000
RUN = "lexlcm8652/"


@pytest.fixture(scope="module")
def small_run_log(tmp_path_factory):
    """4 s of a made-up run: CAMERA at 10 Hz, HEARTBEAT at 1 Hz, two label queries (one with
    pixels, one naming its image by digest), garbage on NOISE."""
    events = []
    for k in range(40):
        events.append((T0 + k * 100_000, RUN + "CAMERA",
                       sample_message(msgs.camera_frame_t, k).encode()))
    for k in range(5):
        events.append((T0 + k * 1_000_000 + 7, RUN + "HEARTBEAT",
                       sample_message(msgs.heartbeat_t, k).encode()))
    rgb = np.arange(48 * 64 * 3, dtype=np.uint8).reshape(48, 64, 3)
    events.append((T0 + 1_500_000, RUN + "LABEL_QUERY", query_to_msg(rgb, 1).encode()))
    events.append((T0 + 1_600_000, RUN + "LABEL_QUERY",
                   query_to_msg(None, 2, digest="ab" * 16).encode()))
    events.append((T0 + 2_000_000, "NOISE", b"not an lcm message"))
    events.sort(key=lambda e: e[0])
    path = write_log(tmp_path_factory.mktemp("info") / "small.lcmlog", events)
    return path, events, rgb


def test_log_info_figures_by_hand(small_run_log):
    path, events, _ = small_run_log
    proc = run_lexlcm("log", "info", str(path), "--json")
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    # first event T0, last the 40th camera frame at 3.9 s (heartbeat 4 at 4.000007 s)
    assert (info["start_utime"], info["end_utime"]) == (T0, T0 + 4_000_007)
    assert info["duration_s"] == pytest.approx(4.000007)
    assert info["events"] == 48 == len(events)
    cam = info["channels"][RUN + "CAMERA"]
    assert (cam["type"], cam["count"], cam["bytes"]) == ("camera_frame_t", 40, 40 * 230465)
    assert cam["rate_hz"] == pytest.approx(40 / 4.000007, rel=1e-4)
    hb = info["channels"][RUN + "HEARTBEAT"]
    assert (hb["type"], hb["count"]) == ("heartbeat_t", 5)
    assert info["channels"]["NOISE"]["type"] == "unknown"
    assert info["channels"][RUN + "LABEL_QUERY"]["count"] == 2
    text = run_lexlcm("log", "info", str(path))
    assert text.returncode == 0, text.stderr
    assert "Duration:       4.000 s" in text.stdout
    row = [line.split() for line in text.stdout.splitlines() if RUN + "CAMERA" in line][0]
    assert row[:4] == [RUN + "CAMERA", "camera_frame_t", "40", "10.00"]


def test_log_info_of_a_file_that_is_no_log(tmp_path):
    bad = tmp_path / "notes.txt"
    bad.write_text("hello, not a log\n")
    proc = run_lexlcm("log", "info", str(bad))
    assert proc.returncode == 2 and "not an LCM log" in proc.stderr


def test_log_frames_writes_camera_and_query_frames_as_png(small_run_log, tmp_path):
    import cv2

    path, _, rgb = small_run_log
    proc = run_lexlcm("log", "frames", str(path), "--channel", "CAMERA", "--out",
                      str(tmp_path / "cam"), "-n", "3")
    assert proc.returncode == 0, proc.stderr
    pngs = sorted((tmp_path / "cam").glob("*.png"))
    assert [p.name for p in pngs] == [f"lexlcm8652_CAMERA_{k:05d}.png" for k in range(3)]
    second = cv2.cvtColor(cv2.imread(str(pngs[1])), cv2.COLOR_BGR2RGB)
    assert np.array_equal(second, image_from_msg(sample_message(msgs.camera_frame_t, 1)))
    query = run_lexlcm("log", "frames", str(path), "--channel", "LABEL_QUERY", "--out",
                       str(tmp_path / "q"))
    assert query.returncode == 0, query.stderr
    (png,) = sorted((tmp_path / "q").glob("*.png"))  # the digest-only query has no pixels
    assert "1 without pixels skipped" in query.stdout
    assert np.array_equal(cv2.cvtColor(cv2.imread(str(png)), cv2.COLOR_BGR2RGB), rgb)
    wrong = run_lexlcm("log", "frames", str(path), "--channel", "HEARTBEAT", "--out",
                       str(tmp_path / "h"))
    assert wrong.returncode == 2 and "carries heartbeat_t" in wrong.stderr


# ---------------------------------------------------------------------- pub

def test_pub_builds_typed_messages_from_yaml():
    control = build_message(message_type("world_control_t"),
                            {"seq": 4, "command": "SHUTDOWN", "object_name": "ball"}, utime=5)
    assert (control.utime, control.seq, control.command, control.object_name) == \
        (5, 4, msgs.world_control_t.SHUTDOWN, "ball")
    beat = build_message(message_type("heartbeat"), {"counter_names": ["A:x", "B:y"],
                                                     "counter_values": [3, 4]}, utime=1)
    assert beat.n_counters == 2  # the length follows the arrays
    assert list(msgs.heartbeat_t.decode(beat.encode()).counter_values) == [3, 4]
    with pytest.raises(ConfigError, match="no field 'comand'; did you mean 'command'"):
        build_message(msgs.world_control_t, {"comand": 1})
    with pytest.raises(ConfigError, match="seq: expected an integer"):
        build_message(msgs.world_control_t, {"seq": "one"})
    with pytest.raises(ConfigError, match="300 does not fit in int8_t"):
        build_message(msgs.world_control_t, {"command": 300})
    with pytest.raises(ConfigError, match="did you mean 'label_t'"):
        message_type("lable_t")


@pytest.mark.udpm
def test_pub_then_echo_on_the_bus(children):
    url = udpm_url(7685)
    spy = Listener("spy", "--url", url, "--echo", "WORLD_CONTROL", "--json", "-n", "2",
                   "--duration", "20", ready_text="listening on")
    children.append(spy)
    proc = run_lexlcm("pub", "WORLD_CONTROL", "world_control_t",
                      "{seq: 9, command: RESET, object_name: toy car}", "--prefix", RUN,
                      "--url", url, "-n", "2", "--rate", "10")
    assert proc.returncode == 0, proc.stderr
    out, _ = spy.finish()
    records = json_lines(out)
    assert [r["channel"] for r in records] == [RUN + "WORLD_CONTROL"] * 2
    assert records[0]["msg"]["command"] == msgs.world_control_t.RESET
    assert records[0]["msg"]["object_name"] == "toy car"
    bad = run_lexlcm("pub", "WORLD_CONTROL", "world_control_t", "{seq: [", "--url", url)
    assert bad.returncode == 2 and "not valid YAML" in bad.stderr


# ---------------------------------------------------------------------- spy --nodes

def test_spy_nodes_from_the_heartbeats_of_a_log(small_run_log):
    path, _, _ = small_run_log
    proc = run_lexlcm("spy", "--log", str(path), "--nodes", "--json")
    assert proc.returncode == 0, proc.stderr
    (node,) = [r for r in json_lines(proc.stdout) if r["final"]]
    last = sample_message(msgs.heartbeat_t, 4)  # seq 4, period 1 s, counters 40, 39, 4
    assert (node["prefix"], node["node"], node["pid"], node["state"]) == \
        (RUN, "learner", 4242, "running")
    assert node["uptime_s"] == pytest.approx(4 * last.heartbeat_period_s)
    assert node["counters"] == {"CAMERA:received": 40, "CAMERA:delivered": 39,
                                "ACTION:published": 4}
    assert node["age_s"] == pytest.approx(0.0)  # the log's last event is this heartbeat
    text = run_lexlcm("spy", "--log", str(path), "--nodes")
    assert f"{RUN}  learner  pid 4242  running  up 4.0 s" in text.stdout
    assert "    CAMERA: received 40, delivered 39" in text.stdout


# ---------------------------------------------------------------------- record --max-size

def test_record_max_size_leaves_large_messages_out_of_the_log(tmp_path):
    """What `lexlcm run --record` does to pixel-carrying label queries (item 8)."""
    import lcm

    from lexlcm.tools.logtools import record

    lc = lcm.LCM("memq://")
    rgb = np.zeros((240, 320, 3), dtype=np.uint8)
    big = query_to_msg(rgb, 1).encode()                      # 230 kB of pixels
    small = query_to_msg(None, 2, digest="cd" * 16).encode()
    frame = sample_message(msgs.camera_frame_t, 0).encode()  # as large, another channel

    def publish_all(node) -> None:
        for channel, data in ((RUN + "LABEL_QUERY", big), (RUN + "LABEL_QUERY", small),
                              (RUN + "CAMERA", frame)):
            lc.publish(channel, data)

    stats = record(tmp_path / "r.lcmlog", lc=lc, duration_s=0.3, on_ready=publish_all,
                   max_size=65_536, max_size_channels=f"{RUN}LABEL_QUERY")
    written = [(c, len(d)) for _, c, d in read_log(tmp_path / "r.lcmlog")]
    assert written == [(RUN + "LABEL_QUERY", len(small)), (RUN + "CAMERA", len(frame))]
    assert stats.omitted == 1


@pytest.mark.udpm
def test_log_frames_from_the_live_bus(children, tmp_path):
    """`lexlcm log frames --channel CAMERA --out DIR -n 2` with no FILE: the live bus."""
    import cv2

    url = udpm_url(7689)
    publisher = Publisher(url, duration_s=6.0, rates="CAMERA=10,HEARTBEAT=2", prefix=RUN)
    children.append(publisher)
    frames = Listener("log", "frames", "--url", url, "--out", str(tmp_path), "-n", "2",
                      ready_text="listening on")
    children.append(frames)
    publisher.go()
    out, err = frames.finish()
    assert "wrote 2 PNG files" in out, err
    pngs = sorted(tmp_path.glob("lexlcm8652_CAMERA_*.png"))
    assert len(pngs) == 2
    rgb = cv2.cvtColor(cv2.imread(str(pngs[0])), cv2.COLOR_BGR2RGB)
    # a sample frame's pixels are (index + k) % 251: find k from the first pixel
    k = int(rgb[0, 0, 0])
    assert np.array_equal(rgb, image_from_msg(sample_message(msgs.camera_frame_t, k)))


@pytest.mark.udpm
def test_record_with_a_prefix_keeps_one_run(children, tmp_path):
    """`lexlcm record FILE --prefix P --channels C`: only run P's channel C is written."""
    url = udpm_url(7679)
    recorder = Listener("record", str(tmp_path / "one.lcmlog"), "--url", url, "--prefix", RUN,
                        "--channels", "LABEL|ACTION", "--duration", "4",
                        ready_text="recording")
    children.append(recorder)
    for prefix in (RUN, "other/"):
        publisher = Publisher(url, duration_s=1.0, rates="LABEL=5,STEP_RESULT=5", prefix=prefix)
        children.append(publisher)
        publisher.go()
        publisher.result()
    recorder.finish()
    channels = {c for _, c, _ in read_log(tmp_path / "one.lcmlog")}
    assert channels == {RUN + "LABEL"}
