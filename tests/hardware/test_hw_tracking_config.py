"""ObjectWatch run lengths, and the driver: config section."""

from __future__ import annotations

import math

import pytest

from hardware_driver.config import DRIVER_PARAMS, DriverConfig
from hardware_driver.tracking import ObjectWatch
from lexlcm.config.loader import load_config
from lexlcm.errors import ConfigError


def watch() -> ObjectWatch:
    return ObjectWatch(lost_frames=3, settle_frames=2, settle_px=1.0)


def test_lost_after_n_consecutive_misses():
    w = watch()
    for found in (True, False, False):
        w.update(found, (10.0, 10.0) if found else None)
    assert not w.lost                   # 2 misses
    w.update(False)
    assert w.lost                       # 3 misses
    w.update(True, (10.0, 10.0))
    assert not w.lost and w.misses == 0


def test_a_detection_in_between_resets_the_miss_count():
    w = watch()
    for found in (False, False, True, False, False):
        w.update(found, (5.0, 5.0) if found else None)
    assert w.misses == 2 and not w.lost


def test_settled_after_n_still_frame_pairs():
    w = watch()
    w.update(True, (10.0, 10.0))
    w.update(True, (10.0, 11.0))        # moved 1.0 px: still (<= settle_px)
    assert not w.settled
    w.update(True, (10.0, 11.0))
    assert w.settled and w.still == 2


def test_motion_or_a_miss_breaks_stillness():
    w = watch()
    for c in [(0.0, 0.0), (0.5, 0.0), (3.0, 0.0), (3.0, 0.0)]:
        w.update(True, c)
    assert w.still == 1                 # the 2.5 px jump restarted the count
    w.update(False)
    w.update(True, (3.0, 0.0))
    assert w.still == 0                 # a miss in between: no pair to compare


def test_a_slow_roll_is_not_taken_for_rest():
    """Stillness was judged frame to frame: an object drifting less than settle_px a frame
    (a far ball rolling slowly) counted as at rest, and its reward was measured mid-roll."""
    w = watch()
    for k in range(20):
        w.update(True, (10.0 + 0.6 * k, 10.0))      # 0.6 px a frame, settle_px 1.0
        assert not w.settled


def test_jitter_about_one_place_is_rest():
    w = watch()
    for c in [(10.0, 10.0), (10.8, 10.0), (9.4, 10.0)]:  # within 1 px of (10, 10), not of each other
        w.update(True, c)
    assert w.settled


def test_restart_keeps_the_last_centroid():
    w = watch()
    w.update(True, (7.0, 8.0))
    w.restart()
    assert (w.misses, w.still, w.frames) == (0, 0, 0)
    assert w.centroid == (7.0, 8.0)


def test_nan_centroid_counts_as_a_miss():
    w = watch()
    w.update(True, (math.nan, math.nan))
    assert w.misses == 1


@pytest.mark.parametrize("kwargs", [dict(lost_frames=0, settle_frames=1, settle_px=1.0),
                                    dict(lost_frames=1, settle_frames=1, settle_px=-1.0)],
                         ids=["zero-frames", "negative-px"])
def test_bad_watch_values(kwargs):
    with pytest.raises(ValueError):
        ObjectWatch(**kwargs)


def test_the_shipped_default_config_has_a_complete_driver_section():
    data = load_config(None).data["driver"]
    assert set(data) == set(DRIVER_PARAMS)
    assert data["camera"] == "firefly2"
    assert data["video_mode"] == "320x240_yuv422"     # the paper's 320x240
    assert data["max_kicks"] == 5                     # section 3.3


@pytest.mark.parametrize("override, key", [
    pytest.param("driver.kicker_baud=1234", "driver.kicker_baud", id="baud-not-standard"),
    pytest.param("driver.frame_rate_hz=25", "driver.frame_rate_hz", id="rate-not-iidc"),
    pytest.param("driver.camera_pitch_deg=0", "driver.camera_pitch_deg", id="level-camera"),
    pytest.param("driver.kick_speed=50", "driver.kick_speed", id="unknown-key"),
])
def test_bad_driver_values_name_the_key(override, key):
    with pytest.raises(ConfigError) as info:
        load_config(None, [override])
    assert key in str(info.value)


def test_unknown_key_suggests_the_nearest():
    with pytest.raises(ConfigError, match="did you mean 'kick_speed_pct'"):
        load_config(None, ["driver.kick_speed=50"])


def test_driver_config_is_read_only_and_replaceable():
    config = DriverConfig(camera="images:x/*.png")
    with pytest.raises(AttributeError):
        config.camera = "v4l2:0"
    changed = config.replace(kicker_port="emulator")
    assert (changed.camera, changed.kicker_port) == ("images:x/*.png", "emulator")
    assert config.kicker_port == "/dev/ttyUSB0"
    assert DriverConfig(**changed.to_dict()).to_dict() == changed.to_dict()


def test_every_driver_key_is_documented():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "hardware.md").read_text()
    table = doc.split("## The `driver:` section", 1)[1]
    missing = [key for key in DRIVER_PARAMS if f"`{key}`" not in table]
    assert missing == []
