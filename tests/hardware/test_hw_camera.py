"""Camera sources other than the FireFly2: images:GLOB and v4l2:N, frame messages, frame numbering."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hardware_driver.camera import CameraExhausted, Frame, FrameSequencer, frame_to_msg
from hardware_driver.camera_images import ImageSequenceCamera
from hardware_driver.camera_sources import open_camera
from hardware_driver.camera_v4l2 import V4L2Camera
from hardware_driver.config import DriverConfig
from lexlcm.bus.conversions import image_from_msg
from lexlcm.errors import HardwareError

#: name -> RGB colour; written out of order so that sorting matters
COLOURS = {"frame_b.png": (0, 200, 0), "frame_a.png": (200, 0, 0), "frame_c.png": (0, 0, 200)}


class FakeTime:
    """A clock and a sleep that advances it."""

    def __init__(self):
        self.now = 100.0
        self.slept: list[float] = []

    def clock(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.now += seconds


@pytest.fixture
def image_dir(tmp_path):
    for name, rgb in COLOURS.items():
        image = np.empty((24, 32, 3), np.uint8)
        image[:] = rgb
        cv2.imwrite(str(tmp_path / name), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return tmp_path


def sequence(image_dir, fake: FakeTime, **kw) -> ImageSequenceCamera:
    camera = ImageSequenceCamera(str(image_dir / "*.png"), frame_rate_hz=10.0, clock=fake.clock,
                                 sleep=fake.sleep, **kw)
    camera.open()
    camera.start()
    return camera


def test_images_come_in_sorted_order_as_rgb(image_dir):
    fake = FakeTime()
    camera = sequence(image_dir, fake, loop=False)
    frames = [camera.grab(1.0) for _ in range(3)]
    assert [tuple(f.pixels[0, 0]) for f in frames] == [(200, 0, 0), (0, 200, 0), (0, 0, 200)]
    assert [f.frame_id for f in frames] == [0, 1, 2]
    # when each fell due on the monotonic clock (100.0 s at start), 100 ms apart at 10 Hz
    assert [f.camera_utime for f in frames] == [100_000_000, 100_100_000, 100_200_000]
    assert all(f.encoding == "rgb8" and f.pixels.shape == (24, 32, 3) for f in frames)


def test_images_are_paced_at_the_frame_rate(image_dir):
    fake = FakeTime()
    camera = sequence(image_dir, fake)
    camera.grab(1.0)                       # due at once
    camera.grab(1.0)                       # due 0.1 s later: sleeps 0.1
    assert fake.slept == pytest.approx([0.1])


def test_grab_gives_up_at_its_timeout(image_dir):
    fake = FakeTime()
    camera = sequence(image_dir, fake)
    camera.grab(1.0)
    assert camera.grab(0.03) is None       # next frame due in 0.1 s
    assert fake.slept == pytest.approx([0.03])
    assert camera.grab(1.0).frame_id == 1  # and it is not skipped


def test_a_late_reader_sees_frames_behind(image_dir):
    fake = FakeTime()
    camera = sequence(image_dir, fake)
    camera.grab(1.0)
    fake.now += 0.35                       # frame 1 was due 0.25 s ago: 2 more periods passed
    assert camera.grab(1.0).frames_behind == 2


def test_the_sequence_loops(image_dir):
    fake = FakeTime()
    camera = sequence(image_dir, fake, loop=True)
    frames = [camera.grab(1.0) for _ in range(4)]
    assert [f.frame_id for f in frames] == [0, 1, 2, 0]
    assert frames[3].camera_utime == 100_300_000  # the clock keeps going


def test_flush_skips_the_images_that_fell_due_meanwhile(image_dir):
    fake = FakeTime()
    camera = sequence(image_dir, fake, loop=True)
    camera.grab(1.0)                        # image 0, due at 100.0
    fake.now += 0.25                        # images 1 and 2 fell due meanwhile (100.1, 100.2)
    assert camera.flush() == 2
    frame = camera.grab(1.0)
    assert (frame.frame_id, frame.camera_utime) == (0, 100_300_000)  # the next one, looped


def test_without_loop_the_end_is_an_error(image_dir):
    fake = FakeTime()
    camera = sequence(image_dir, fake, loop=False)
    for _ in range(3):
        camera.grab(1.0)
    with pytest.raises(CameraExhausted, match="ended after 3 images"):
        camera.grab(1.0)


def test_frames_are_resized_to_the_configured_size(image_dir):
    fake = FakeTime()
    camera = sequence(image_dir, fake, width=16, height=12)
    assert camera.grab(1.0).pixels.shape == (12, 16, 3)


def test_no_matching_file_is_a_hardware_error(tmp_path):
    with pytest.raises(HardwareError, match="no file matches"):
        ImageSequenceCamera(str(tmp_path / "*.png")).open()


def test_an_unreadable_image_is_a_hardware_error(tmp_path):
    (tmp_path / "broken.png").write_bytes(b"not a png")
    fake = FakeTime()
    camera = sequence(tmp_path, fake)
    with pytest.raises(HardwareError, match="cannot read image"):
        camera.grab(1.0)


def test_a_missing_v4l2_device_is_a_hardware_error():
    with pytest.raises(HardwareError, match="cannot open /dev/video97"):
        V4L2Camera(97).open()


@pytest.mark.parametrize("source, kind", [
    pytest.param("images:/tmp/x/*.png", ImageSequenceCamera, id="images"),
    pytest.param("v4l2:2", V4L2Camera, id="v4l2"),
])
def test_open_camera_parses_sources(source, kind):
    camera = open_camera(source, DriverConfig(frame_rate_hz=15.0, image_width=160,
                                              image_height=120))
    assert isinstance(camera, kind)
    assert camera.source == source
    assert camera.frame_rate_hz == 15.0


@pytest.mark.parametrize("source, message", [
    pytest.param("images:", "needs a glob", id="images-without-glob"),
    pytest.param("v4l2:front", "v4l2:N", id="v4l2-not-a-number"),
    pytest.param("gige:1", "unknown camera source 'gige:1'", id="unknown-kind"),
])
def test_open_camera_refuses_bad_sources(source, message):
    with pytest.raises(HardwareError, match=message):
        open_camera(source, DriverConfig())


def test_rgb_frames_round_trip_through_the_message():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    msg = frame_to_msg(Frame(rgb, "rgb8", camera_utime=123, frame_id=9), frame_seq=4,
                       trial_id=11)
    assert (msg.frame_seq, msg.camera_utime, msg.trial_id, msg.encoding) == (4, 123, 11, "rgb8")
    assert np.array_equal(image_from_msg(msg), rgb)


@pytest.mark.parametrize("stamps, seqs, lost", [
    pytest.param([0, 33_333, 66_667, 100_000], [0, 1, 2, 3], 0, id="steady"),
    # frame at 100 000 missing: 133 333 - 66 667 is two periods
    pytest.param([0, 33_333, 66_667, 133_333], [0, 1, 2, 4], 1, id="one-dropped"),
    # jitter below half a period is no loss; a repeated stamp still advances by one
    pytest.param([0, 30_000, 70_000, 70_000], [0, 1, 2, 3], 0, id="jitter"),
])
def test_frame_sequencer_leaves_gaps_for_lost_frames(stamps, seqs, lost):
    sequencer = FrameSequencer(30.0)
    assert [sequencer.next(t) for t in stamps] == seqs
    assert sequencer.lost == lost


def test_a_looping_replay_decodes_each_file_once(image_dir, monkeypatch):
    reads = []
    real_imread = cv2.imread
    monkeypatch.setattr(cv2, "imread", lambda path, *a: reads.append(path) or real_imread(path, *a))
    fake = FakeTime()
    camera = sequence(image_dir, fake, loop=True)
    frames = [camera.grab(1.0) for _ in range(7)]
    assert len(reads) == 3
    assert [tuple(f.pixels[0, 0]) for f in frames][3:6] == [(200, 0, 0), (0, 200, 0), (0, 0, 200)]


def test_without_cache_room_every_grab_reads_the_file(image_dir, monkeypatch):
    reads = []
    real_imread = cv2.imread
    monkeypatch.setattr(cv2, "imread", lambda path, *a: reads.append(path) or real_imread(path, *a))
    fake = FakeTime()
    camera = sequence(image_dir, fake, loop=True, cache_bytes=0)
    for _ in range(4):
        camera.grab(1.0)
    assert len(reads) == 4
