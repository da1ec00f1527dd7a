"""The FireFly2 backend's set-up, control and recovery against a fake libdc1394 (tests/hardware/fake_dc1394.py).

The fake stands under the ctypes calls: the backend's own code runs unchanged,
with the C library's return codes and out-parameters.
"""

from __future__ import annotations

import numpy as np
import pytest
from fake_dc1394 import FakeLibdc1394

from hardware_driver import dc1394
from hardware_driver.camera_firefly2 import FireFly2Camera, debayer
from lexlcm.errors import HardwareError

#: a 2x2 uyvy frame (4 bytes a row)
UYVY = bytes([1, 2, 3, 4, 5, 6, 7, 8])


def camera_on(fake: FakeLibdc1394, **kw) -> FireFly2Camera:
    kw.setdefault("frame_rate_hz", 30.0)
    return FireFly2Camera(library=fake, **kw)


def push(fake: FakeLibdc1394, n: int = 1) -> list[int]:
    return [fake.push_frame(UYVY, width=2, height=2, stride=4) for _ in range(n)]


def test_a_camera_left_streaming_is_stopped_before_its_mode_is_set():
    """After a crash the camera still transmits and refuses a new mode until it stops."""
    fake = FakeLibdc1394(streaming=True)
    camera = camera_on(fake, reset_on_open=True)
    camera.open()
    calls = fake.calls
    assert calls.index("dc1394_reset_bus") < calls.index("dc1394_video_set_transmission") \
        < calls.index("dc1394_video_set_mode")
    assert fake.mode == 65 and not fake.transmitting
    camera.start()
    assert fake.transmitting and fake.capturing
    camera.close()
    assert not fake.transmitting and not fake.capturing


def test_no_bus_reset_unless_asked():
    fake = FakeLibdc1394()
    camera_on(fake).open()
    assert "dc1394_reset_bus" not in fake.calls


def test_an_unsupported_mode_fails_clearly_at_open():
    fake = FakeLibdc1394(modes=(67, 69))
    with pytest.raises(HardwareError, match=r"video mode 320x240_yuv422 is not supported "
                                            r"\(driver.video_mode; this camera has "
                                            r"640x480_yuv422, 640x480_mono8\)"):
        camera_on(fake).open()


def test_an_unsupported_frame_rate_fails_clearly_at_open():
    fake = FakeLibdc1394(rates={65: (34, 35)})        # 7.5 and 15 Hz only
    with pytest.raises(HardwareError, match=r"30 Hz is not supported in 320x240_yuv422 "
                                            r"\(driver.frame_rate_hz; this camera has 7.5, 15\)"):
        camera_on(fake).open()


def test_features_are_manual_by_default_written_and_read_back():
    fake = FakeLibdc1394()
    camera = camera_on(fake, features={"shutter": 300, "gain": 20,
                                       "white_balance": (480, 520)})
    camera.open()
    assert set(fake.feature_mode) == set(dc1394.FEATURES.values())
    assert set(fake.feature_mode.values()) == {dc1394.DC1394_FEATURE_MODE_MANUAL}
    assert camera.feature_values == {"brightness": 100, "exposure": 100, "white_balance": (480, 520),
                                     "gamma": 100, "shutter": 300, "gain": 20}


def test_auto_features_are_asked_for():
    fake = FakeLibdc1394()
    camera_on(fake, feature_mode="auto").open()
    assert set(fake.feature_mode.values()) == {dc1394.DC1394_FEATURE_MODE_AUTO}


def test_a_feature_value_the_camera_does_not_take_fails_at_open():
    fake = FakeLibdc1394(feature_max=4095)
    with pytest.raises(HardwareError, match="shutter was set to 5000 but reads back 4095"):
        camera_on(fake, features={"shutter": 5000}).open()


def test_dequeue_errors_below_the_limit_are_counted_not_fatal():
    fake = FakeLibdc1394()
    camera = camera_on(fake, max_consecutive_errors=3)
    camera.open()
    camera.start()
    fake.dequeue_failures = 2
    push(fake)
    assert camera.grab(0.01) is None and camera.grab(0.01) is None
    frame = camera.grab(0.01)
    assert frame is not None and frame.pixels.tolist() == [[[1, 2], [3, 4]], [[5, 6], [7, 8]]]
    assert camera.stats["dequeue_errors"] == 2 and camera.stats["reopens"] == 0
    fake.dequeue_failures = 2                         # a new run of errors starts from 0
    assert camera.grab(0.01) is None and camera.grab(0.01) is None
    assert camera.stats["reopens"] == 0


def test_too_many_errors_in_a_row_reopen_the_camera():
    fake = FakeLibdc1394()
    camera = camera_on(fake, max_consecutive_errors=3)
    camera.open()
    camera.start()
    fake.dequeue_failures = 3
    for _ in range(3):
        assert camera.grab(0.01) is None
    assert camera.stats["reopens"] == 1
    assert fake.calls.count("dc1394_camera_new") == 2
    assert fake.calls.count("dc1394_capture_setup") == 2
    assert fake.transmitting and fake.capturing
    push(fake)
    assert camera.grab(0.01) is not None


def test_a_failed_reopen_is_an_error():
    fake = FakeLibdc1394()
    camera = camera_on(fake, max_consecutive_errors=2)
    camera.open()
    camera.start()
    fake.dequeue_failures = 2
    fake.open_failures = 1
    assert camera.grab(0.01) is None
    with pytest.raises(HardwareError, match="reopening after 2 errors in a row failed"):
        camera.grab(0.01)


def test_a_corrupt_frame_is_dropped_and_given_back():
    fake = FakeLibdc1394()
    camera = camera_on(fake)
    camera.open()
    camera.start()
    bad, good = push(fake, 2)
    fake.corrupt_ids.add(bad)
    assert camera.grab(0.01) is None
    frame = camera.grab(0.01)
    assert frame.frame_id == good
    assert camera.stats["corrupt_frames"] == 1
    assert fake.calls.count("dc1394_capture_enqueue") == 2


def test_flush_empties_the_ring_so_the_next_frame_is_a_new_one():
    fake = FakeLibdc1394()
    camera = camera_on(fake)
    camera.open()
    camera.start()
    push(fake, 3)                                     # captured during the action
    assert camera.flush() == 3 and fake.waiting == 0
    (after,) = push(fake)
    assert camera.grab(0.01).frame_id == after


@pytest.mark.parametrize("pattern, layout", [
    pytest.param("rggb", ("R", "G", "G", "B"), id="rggb"),
    pytest.param("bggr", ("B", "G", "G", "R"), id="bggr"),
    pytest.param("grbg", ("G", "R", "B", "G"), id="grbg"),
    pytest.param("gbrg", ("G", "B", "R", "G"), id="gbrg"),
])
def test_debayer_follows_the_tile_order(pattern, layout):
    """A red scene through each mosaic: the sensor sees 200 on R sites, 0 elsewhere."""
    raw = np.zeros((8, 8), np.uint8)
    for index, site in enumerate(layout):
        if site == "R":
            raw[index // 2::2, index % 2::2] = 200
    rgb = debayer(raw, pattern)
    assert rgb.shape == (8, 8, 3)
    centre = rgb[2:6, 2:6].reshape(-1, 3)
    assert (centre[:, 0] == 200).all() and (centre[:, 1:] == 0).all()


def test_a_mono8_mode_with_a_pattern_publishes_rgb8():
    fake = FakeLibdc1394()
    camera = camera_on(fake, video_mode="640x480_mono8", bayer_pattern="rggb")
    assert camera.encoding == "rgb8"
    camera.open()
    camera.start()
    raw = np.zeros((4, 4), np.uint8)
    raw[0::2, 0::2] = 200
    fake.push_frame(raw.tobytes(), width=4, height=4, stride=4)
    frame = camera.grab(0.01)
    assert frame.encoding == "rgb8" and frame.pixels.shape == (4, 4, 3)
    assert frame.pixels[1, 1].tolist() == [200, 0, 0]
