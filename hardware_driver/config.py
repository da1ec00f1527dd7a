"""Driver parameters: the spec (:data:`DRIVER_PARAMS`) and the validated values (:class:`DriverConfig`).

The ``driver:`` YAML section is one flat mapping checked key by key by
:mod:`lexlcm.config.schema` against :data:`DRIVER_PARAMS`, so a bad value is a
:class:`~lexlcm.errors.ConfigError` naming the key path
(``driver.kicker_baud: expected an integer (one of 9600, ...), got 1234``).

Lengths are metres, angles degrees, times seconds. The camera geometry
defaults are those of the PyBullet world (``bullet_world.config``) so that the
two worlds hand the learner similar images; on the real robot they must be
measured (docs/hardware.md, "Calibration").

This module imports nothing heavier than :mod:`lexlcm.plugins`: every config
load imports it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from lexlcm.plugins import Param, validate_params

__all__ = ["DRIVER_PARAMS", "DriverConfig", "VIDEO_MODES", "FRAME_RATES_HZ", "BAYER_PATTERNS",
           "FEATURE_KEYS"]

#: ``driver:`` keys of the FireFly2's image features -> libdc1394 feature names.
FEATURE_KEYS: dict[str, str] = {"camera_shutter": "shutter", "camera_gain": "gain",
                                "camera_brightness": "brightness", "camera_gamma": "gamma",
                                "camera_exposure": "exposure",
                                "camera_white_balance": "white_balance"}

#: FireFly2 video modes the driver can publish: name -> (libdc1394 mode, width, height, encoding).
VIDEO_MODES: dict[str, tuple[int, int, int, str]] = {
    "320x240_yuv422": (65, 320, 240, "uyvy"),   # DC1394_VIDEO_MODE_320x240_YUV422, the paper's
    "640x480_yuv422": (67, 640, 480, "uyvy"),   # DC1394_VIDEO_MODE_640x480_YUV422
    "640x480_rgb8": (68, 640, 480, "rgb8"),     # DC1394_VIDEO_MODE_640x480_RGB8
    "640x480_mono8": (69, 640, 480, "mono8"),   # DC1394_VIDEO_MODE_640x480_MONO8 (Y8, raw Bayer)
}
#: Bayer tile orders a ``mono8`` mode may carry ("" = a grey image).
BAYER_PATTERNS: tuple[str, ...] = ("", "rggb", "gbrg", "grbg", "bggr")
#: IIDC fixed frame rates (libdc1394's DC1394_FRAMERATE_1_875 = 32 ... _240 = 39).
FRAME_RATES_HZ: tuple[float, ...] = (1.875, 3.75, 7.5, 15.0, 30.0, 60.0, 120.0, 240.0)

DRIVER_PARAMS: dict[str, Param] = {
    # --- camera
    "camera": Param(str, "firefly2", "camera source: 'firefly2' or 'firefly2:GUID' (libdc1394), "
                    "'images:GLOB' (a sorted image sequence) or 'v4l2:N' (opencv); "
                    "--camera overrides it"),
    "video_mode": Param(str, "320x240_yuv422", "FireFly2 video mode (the paper: 320x240)",
                        choices=tuple(VIDEO_MODES)),
    "frame_rate_hz": Param(float, 30.0, "camera frame rate; also the pace of images: and v4l2:",
                           choices=FRAME_RATES_HZ),
    "iso_speed_mbps": Param(int, 400, "IEEE 1394 isochronous speed", choices=(100, 200, 400, 800)),
    "dma_buffers": Param(int, 8, "libdc1394 ring buffer frames (frames_behind can reach this)",
                         low=2, high=64),
    "grab_timeout_s": Param(float, 2.0, "no frame for this long is a camera failure",
                            low=0.05, high=60.0),
    "reset_on_open": Param(bool, False, "FireFly2: reset the IEEE 1394 bus before configuring "
                           "the camera"),
    "max_consecutive_errors": Param(int, 5, "FireFly2: failed dequeues or corrupt frames in a "
                                    "row before the camera is reopened", low=1, high=1000),
    "bayer_pattern": Param(str, "", "FireFly2 mono8 modes: the sensor's Bayer tile order "
                           "(frames are debayered to rgb8); '' = a grey image",
                           choices=BAYER_PATTERNS),
    "camera_feature_mode": Param(str, "manual", "FireFly2 shutter, gain, white balance, "
                                 "brightness, gamma, exposure: 'manual' (fixed, so the colours "
                                 "do not drift) or 'auto'", choices=("manual", "auto")),
    "camera_shutter": Param(int, None, "FireFly2 shutter, camera units; null: keep the "
                            "camera's value (fixed in manual mode)", low=0, nullable=True),
    "camera_gain": Param(int, None, "FireFly2 gain, camera units; null: keep", low=0,
                         nullable=True),
    "camera_brightness": Param(int, None, "FireFly2 brightness, camera units; null: keep",
                               low=0, nullable=True),
    "camera_gamma": Param(int, None, "FireFly2 gamma, camera units; null: keep", low=0,
                          nullable=True),
    "camera_exposure": Param(int, None, "FireFly2 auto-exposure reference, camera units; "
                             "null: keep", low=0, nullable=True),
    "camera_white_balance": Param(list, None, "FireFly2 white balance [u_b, v_r], camera "
                                  "units; null: keep", item=int, nullable=True),
    "images_loop": Param(bool, True, "images: start the sequence again after its last image"),
    "image_width": Param(int, 320, "width of images: and v4l2: frames (resized if different)",
                         low=16, high=4096),
    "image_height": Param(int, 240, "height of images: and v4l2: frames (resized if different)",
                          low=16, high=4096),
    # --- camera calibration (pinhole, for ground-plane distances; docs/hardware.md)
    "camera_height_m": Param(float, 0.6, "optical centre above the floor", low=0.01, high=5.0),
    "camera_pitch_deg": Param(float, 53.0, "optical axis below the horizontal", low=1.0,
                              high=90.0),
    "camera_offset_m": Param(float, -0.1, "optical centre ahead of the robot centre "
                             "(negative = behind)", low=-2.0, high=2.0),
    "camera_fov_deg": Param(float, 50.0, "vertical field of view; used when fy_px is null",
                            low=5.0, high=150.0),
    "fx_px": Param(float, None, "focal length along x, pixels (calibration); null: = fy",
                   low=1.0, nullable=True),
    "fy_px": Param(float, None, "focal length along y, pixels (calibration); null: from "
                   "camera_fov_deg", low=1.0, nullable=True),
    "cx_px": Param(float, None, "principal point x, pixels; null: (width - 1) / 2", nullable=True),
    "cy_px": Param(float, None, "principal point y, pixels; null: (height - 1) / 2",
                   nullable=True),
    "calibration_file": Param(str, "", "a file of 'lexlcm driver calibrate' (intrinsics, "
                              "distortion, floor homography); it replaces the pinhole model "
                              "above for the reward; '' = none"),
    # --- kicker / base microcontroller (docs/hardware.md, "Serial protocol")
    "kicker_port": Param(str, "/dev/ttyUSB0", "serial port of the kicker/base microcontroller, "
                         "a pyserial URL, or 'emulator'; --kicker overrides it"),
    "kicker_baud": Param(int, 115200, "serial baud rate",
                         choices=(9600, 19200, 38400, 57600, 115200, 230400)),
    "kicker_ack_timeout_s": Param(float, 0.3, "wait for OK/ERR before sending again",
                                  low=0.01, high=10.0),
    "kicker_retries": Param(int, 3, "resends of an unanswered command (same seq)", low=0,
                            high=20),
    "kicker_motion_timeout_s": Param(float, 10.0, "wait for DONE after OK", low=0.1, high=120.0),
    "kick_speed_pct": Param(int, 100, "kicking arm speed, percent of the firmware's maximum",
                            low=1, high=100),
    "emulator_motion_s": Param(float, 0.2, "how long the firmware emulator takes per motion",
                               low=0.0, high=10.0),
    "emulator_watchdog_s": Param(float, 0.25, "the firmware emulator's watchdog period T "
                                 "(a motion stops after 2T without a line from the host)",
                                 low=0.01, high=10.0),
    "emulator_motion_cap_s": Param(float, 15.0, "the firmware emulator's longest motion",
                                   low=0.1, high=120.0),
    # --- task (sections 3.2.3 and 3.3)
    "working_distance_m": Param(float, 0.31, "robot centre to object centre when facing it",
                                low=0.05, high=3.0),
    "circle_angle_deg": Param(float, 40.0, "angle of one move around the object (actions 1, 2)",
                              low=1.0, high=180.0),
    "approach_after_action": Param(bool, True, "after each action, drive back to the working "
                                   "distance facing the object (as the PyBullet world does)"),
    "approach_tolerance_m": Param(float, 0.02, "skip that approach when the base would move "
                                  "less than this (and turn less than 2 degrees)",
                                  low=0.0, high=1.0),
    "object_height_m": Param(float, 0.05, "height of an object's image centroid above the floor "
                             "(the back-projection plane)", low=0.0, high=1.0),
    "reward_scale": Param(float, 1.0, "reward per metre of object displacement",
                          low=0.0, low_open=True, high=1000.0),
    "max_kicks": Param(int, 5, "kicks per trial (5 in the paper)", low=1, high=1000),
    "max_steps": Param(int, 30, "actions per trial", low=1, high=100000),
    "lost_frames": Param(int, 10, "object not found in this many consecutive frames = lost",
                         low=1, high=1000),
    "settle_frames": Param(int, 10, "object at rest = centroid still for this many frames",
                           low=1, high=1000),
    "settle_px": Param(float, 1.5, "still = the centroid stays within this many pixels of one "
                       "place", low=0.0, high=100.0),
    "settle_max_s": Param(float, 8.0, "longest wait for a kicked object to stop, on the "
                          "camera's clock", low=0.0, high=120.0),
    "start_wait_s": Param(float, 5.0, "START_TRIAL waits this long for the object to be in view",
                          low=0.0, high=600.0),
}


class DriverConfig:
    """Validated driver parameters, read-only, one attribute per key of :data:`DRIVER_PARAMS`.

    Args:
        **values: any subset of the keys; the rest take their defaults.

    Raises:
        ConfigError: an unknown key, a wrong type or a value out of range.
    """

    __slots__ = ("_values",)

    def __init__(self, **values: Any):
        object.__setattr__(self, "_values",
                           validate_params(DRIVER_PARAMS, values, key_path="driver", source=None))

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any] | None) -> "DriverConfig":
        """The config of a (possibly partial) ``driver:`` section."""
        return cls(**dict(raw or {}))

    def __getattr__(self, name: str) -> Any:
        try:
            return object.__getattribute__(self, "_values")[name]
        except KeyError:
            raise AttributeError(f"DriverConfig has no parameter {name!r}") from None

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("DriverConfig is read-only; use replace()")

    def replace(self, **changes: Any) -> "DriverConfig":
        """A copy with some values changed (validated again)."""
        return DriverConfig(**{**self._values, **changes})

    def to_dict(self) -> dict[str, Any]:
        """The values as the ``driver:`` YAML section that makes this config."""
        return dict(self._values)

    def __repr__(self) -> str:
        return f"DriverConfig({self._values!r})"
