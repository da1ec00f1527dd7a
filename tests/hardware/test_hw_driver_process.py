"""``lexlcm driver`` as a real process (images camera + firmware emulator) against a learner over udpm://.

The learner side is this test: a :class:`~lexlcm.bus.node.Node` with the same
Requesters a learner uses, on the test multicast port with a channel prefix of
its own (tests/conftest.py), so it cannot hear or disturb anything else.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

from lexlcm.bus.node import (
    ACTION,
    CAMERA,
    STEP_RESULT,
    TRIAL_EVENT,
    WORLD_CONTROL,
    HeartbeatMonitor,
    Node,
    Requester,
)
from lexlcm.msgs import (
    action_t,
    camera_frame_t,
    step_result_t,
    trial_event_t,
    world_control_t,
)

pytestmark = [pytest.mark.udpm, pytest.mark.slow, pytest.mark.timeout(180)]

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def recording(tmp_path):
    """Three identical 161x121 frames: a red disc at the centre of green carpet."""
    from hwhelpers import scene_image

    for i in range(3):
        rgb = scene_image((80, 60))
        cv2.imwrite(str(tmp_path / f"frame{i:03d}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return tmp_path


def start_driver(url: str, prefix: str, camera: str, *extra: str) -> subprocess.Popen:
    settings = {
        "lcm.url": url, "lcm.prefix": prefix, "lcm.heartbeat_period_s": 0.2,
        "driver.image_width": 161, "driver.image_height": 121,
        "driver.camera_pitch_deg": 90, "driver.camera_height_m": 1.0,
        "driver.camera_offset_m": 0.31, "driver.fx_px": 100.0, "driver.fy_px": 100.0,
        "driver.object_height_m": 0.0, "driver.lost_frames": 3, "driver.settle_frames": 3,
        "driver.emulator_motion_s": 0.05,
    }
    argv = [sys.executable, "-m", "lexlcm", "driver", "--camera", camera, "--kicker", "emulator"]
    for key, value in settings.items():
        argv += ["--set", f"{key}={value}"]
    env = dict(os.environ)
    env.pop("LCM_DEFAULT_URL", None)
    return subprocess.Popen([*argv, *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=str(REPO), env=env)


@pytest.fixture
def driver_process():
    procs: list[subprocess.Popen] = []

    def start(*args) -> subprocess.Popen:
        proc = start_driver(*args)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=20)


def learner_node(url: str, prefix: str):
    node = Node("learner", url=url, prefix=prefix, heartbeat_period_s=None)
    frames: dict[int, camera_frame_t] = {}
    node.subscribe(CAMERA, camera_frame_t, lambda ch, m: frames.setdefault(m.frame_seq, m))
    return node, frames


def test_driver_process_serves_a_trial_over_udpm(udpm_test_url, unique_prefix, recording,
                                                 driver_process):
    proc = driver_process(udpm_test_url, unique_prefix, f"images:{recording}/*.png")
    node, frames = learner_node(udpm_test_url, unique_prefix)
    try:
        monitor = HeartbeatMonitor(node, timeout_s=2.0)
        assert monitor.wait_alive("hardware_driver", 60.0), proc.stderr and proc.poll()
        control = Requester(node, WORLD_CONTROL, TRIAL_EVENT, trial_event_t,
                            reply_seq_field="control_seq", timeout_s=5.0, retries=2)
        stepper = Requester(node, ACTION, STEP_RESULT, step_result_t, timeout_s=10.0, retries=2)

        start = world_control_t()
        start.command, start.trial_id, start.trial_index = world_control_t.START_TRIAL, 21, 0
        start.object_name, start.phase = "ball", "behavior"
        event = control.request(start)
        assert (event.event, event.trial_id, event.object_name) == (trial_event_t.START, 21,
                                                                     "ball")
        node.spin(until=lambda: event.first_frame_seq in frames, timeout_s=5.0)
        first = frames[event.first_frame_seq]
        assert (first.trial_id, first.width, first.height, first.encoding) == (21, 161, 121,
                                                                               "rgb8")

        kick = action_t()
        kick.trial_id, kick.action = 21, action_t.KICK
        result = stepper.request(kick)
        assert (result.status, result.kicks_in_trial, result.steps_in_trial) == \
            (step_result_t.STATUS_OK, 1, 1)
        assert result.displacement_m == pytest.approx(0.0, abs=1e-9)  # a recording never moves
        node.spin(until=lambda: result.frame_seq in frames, timeout_s=5.0)
        assert frames[result.frame_seq].trial_id == 21
        assert stepper.stats["failures"] == 0

        bye = world_control_t()
        bye.command = world_control_t.SHUTDOWN
        assert control.request(bye).event == trial_event_t.SHUTTING_DOWN
        assert proc.wait(timeout=20) == 0
    finally:
        node.close()
    stderr = proc.communicate(timeout=20)[1]
    assert "kicker on /dev/pts/" in stderr and "LEXKICK 2" in stderr
    assert "stopped: camera images:" in stderr


def test_sigterm_stops_the_driver_cleanly(udpm_test_url, unique_prefix, recording,
                                          driver_process):
    proc = driver_process(udpm_test_url, unique_prefix, f"images:{recording}/*.png")
    node, frames = learner_node(udpm_test_url, unique_prefix)
    try:
        # frames flow without anyone asking (the hardware's 30 Hz stream)
        assert node.spin(until=lambda: len(frames) >= 5, timeout_s=60.0), proc.poll()
        assert all(f.trial_id == -1 for f in frames.values())
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0
    finally:
        node.close()
    stderr = proc.communicate(timeout=20)[1]
    assert "stopped: camera images:" in stderr
    assert "Traceback" not in stderr


def test_no_firefly2_is_one_line_on_the_command_line(udpm_test_url, unique_prefix,
                                                     driver_process):
    proc = driver_process(udpm_test_url, unique_prefix, "firefly2")
    assert proc.wait(timeout=60) == 2
    stderr = proc.communicate(timeout=20)[1]
    last = stderr.strip().splitlines()[-1]
    # without libdc1394 installed it says so; with it and no camera, that no camera was found
    assert last.startswith("lexlcm driver: error: ")
    assert "libdc1394" in last
    assert "Traceback" not in stderr
