"""``firefly2``: the robot's FireFly2 on IEEE 1394, through libdc1394 v2 (:mod:`hardware_driver.dc1394`).

Capture follows libdc1394's own example order: ``dc1394_new``,
``dc1394_camera_enumerate``, ``dc1394_camera_new``, a bus reset if
``reset_on_open``, ISO transmission OFF (after a crash the camera may still be
streaming, and it takes no new mode while it does), operation mode, ISO
speed, video mode and frame rate (each checked against what the camera says
it supports), the image features (shutter, gain, white balance, brightness,
gamma, exposure: manual by default, so that no automatic control drifts the
colours the learner's features are made of; every value is read back),
``dc1394_capture_setup`` (DMA ring of ``dma_buffers``),
``dc1394_video_set_transmission(ON)``; then per frame
``dc1394_capture_dequeue`` (after ``select`` on the capture file descriptor,
for a timeout), ``dc1394_capture_is_frame_corrupt`` and
``dc1394_capture_enqueue`` once the pixels are copied; finally transmission
OFF, ``dc1394_capture_stop``, ``dc1394_camera_free``, ``dc1394_free``.

Recovery: a failed dequeue or a corrupt frame is counted, not fatal; after
``max_consecutive_errors`` of them in a row the camera is closed and opened
again (once per run of errors), and only a failed reopen is an error.
:meth:`FireFly2Camera.flush` empties the DMA ring, so that the next frame was
captured after the call (the driver calls it when an action has ended).
Timestamps: the IEEE 1394 stack stamps frames on the wall clock
(microseconds since the Unix epoch); ``camera_utime`` is that instant on the
host's monotonic clock, the one every backend uses.
"""

from __future__ import annotations

import ctypes
import logging
import select
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from hardware_driver.camera import Camera, Frame
from hardware_driver.config import FRAME_RATES_HZ, VIDEO_MODES
from hardware_driver.dc1394 import (
    COLOR_FILTERS,
    DC1394_BYTE_ORDER_YUYV,
    DC1394_CAPTURE_FLAGS_DEFAULT,
    DC1394_CAPTURE_POLICY_POLL,
    DC1394_FRAMERATE_1_875,
    DC1394_ISO_SPEED,
    DC1394_OFF,
    DC1394_ON,
    DC1394_OPERATION_MODE_LEGACY,
    DC1394_FEATURE_MODE_AUTO,
    DC1394_FEATURE_MODE_MANUAL,
    DC1394_SUCCESS,
    DC1394_TRUE,
    FEATURES,
    LIBRARY_NAMES,
    FrameRates,
    VideoFrame,
    VideoModes,
    enumerate_guids,
    error_text,
    load_library,
)
from lexlcm.errors import HardwareError

log = logging.getLogger(__name__)

__all__ = ["FireFly2Camera", "debayer"]

#: OpenCV's conversion for each tile order as libdc1394 names it (OpenCV names a
#: pattern by the second row's second and third pixels, so RGGB is its "BG").
_BAYER_TO_RGB = {"rggb": "COLOR_BayerBG2RGB", "gbrg": "COLOR_BayerGR2RGB",
                 "grbg": "COLOR_BayerGB2RGB", "bggr": "COLOR_BayerRG2RGB"}


def debayer(raw: np.ndarray, pattern: str) -> np.ndarray:
    """An ``(H, W)`` uint8 sensor image as ``(H, W, 3)`` RGB.

    Demosaiced for a Bayer ``pattern`` (``rggb``, ...); with an empty pattern
    the grey image is copied into the three channels.
    """
    import cv2

    if not pattern:
        return np.repeat(raw[:, :, None], 3, axis=2)
    return cv2.cvtColor(np.ascontiguousarray(raw), getattr(cv2, _BAYER_TO_RGB[pattern]))


def _wall_to_monotonic_us() -> int:
    """Add this to a wall-clock microsecond stamp to put it on the monotonic clock."""
    return time.monotonic_ns() // 1000 - time.time_ns() // 1000


class FireFly2Camera(Camera):
    """The robot's Point Grey FireFly2 (any IIDC camera, really) through libdc1394.

    Args:
        guid: the camera's 64-bit GUID; None takes the first camera found.
        video_mode: a key of :data:`hardware_driver.config.VIDEO_MODES`.
        frame_rate_hz: one of :data:`hardware_driver.config.FRAME_RATES_HZ`.
        iso_speed_mbps: 100, 200, 400 or 800.
        dma_buffers: frames in the DMA ring.
        library_names: shared-library names to try (tests point this at a missing one).
        library: an already loaded libdc1394 (or a stand-in with its functions);
            overrides ``library_names``.
        reset_on_open: reset the IEEE 1394 bus before configuring the camera.
        max_consecutive_errors: failed dequeues or corrupt frames in a row
            before the camera is reopened.
        feature_mode: ``"manual"`` (every feature fixed: a configured value is
            written, the others keep the camera's current one) or ``"auto"``.
        features: configured values by name (``shutter``, ``gain``,
            ``brightness``, ``gamma``, ``exposure``: camera units;
            ``white_balance``: ``(u_b, v_r)``); a None value is not written.
        bayer_pattern: for ``mono8`` modes, the sensor's tile order (``rggb``,
            ``gbrg``, ``grbg``, ``bggr``): frames are debayered to ``rgb8``;
            ``""``: the grey image as ``rgb8``.

    Attributes:
        feature_values: every feature as read back after it was set.
        stats: ``dequeue_errors``, ``corrupt_frames``, ``reopens``, ``flushed``.
    """

    def __init__(self, *, guid: int | None = None, video_mode: str = "320x240_yuv422",
                 frame_rate_hz: float = 30.0, iso_speed_mbps: int = 400, dma_buffers: int = 8,
                 library_names: Sequence[str] = LIBRARY_NAMES, library: Any = None,
                 reset_on_open: bool = False, max_consecutive_errors: int = 5,
                 feature_mode: str = "manual",
                 features: dict[str, Any] | None = None, bayer_pattern: str = ""):
        if video_mode not in VIDEO_MODES:
            raise ValueError(f"unknown video mode {video_mode!r} (known: {', '.join(VIDEO_MODES)})")
        if frame_rate_hz not in FRAME_RATES_HZ:
            raise ValueError(f"frame_rate_hz must be one of {FRAME_RATES_HZ}, got {frame_rate_hz}")
        if iso_speed_mbps not in DC1394_ISO_SPEED:
            raise ValueError(f"iso_speed_mbps must be one of {tuple(DC1394_ISO_SPEED)}")
        if feature_mode not in ("manual", "auto"):
            raise ValueError(f"feature_mode must be 'manual' or 'auto', got {feature_mode!r}")
        unknown = set(features or {}) - set(FEATURES)
        if unknown:
            raise ValueError(f"unknown camera features {sorted(unknown)} (known: "
                             f"{', '.join(FEATURES)})")
        if bayer_pattern and bayer_pattern not in COLOR_FILTERS:
            raise ValueError(f"bayer_pattern must be one of {', '.join(COLOR_FILTERS)} or '', "
                             f"got {bayer_pattern!r}")
        if max_consecutive_errors < 1:
            raise ValueError(f"max_consecutive_errors must be >= 1, got {max_consecutive_errors}")
        self.guid = guid
        self.video_mode = video_mode
        self.mode_id, self.width, self.height, self.sensor_encoding = VIDEO_MODES[video_mode]
        self.encoding = "rgb8" if self.sensor_encoding == "mono8" else self.sensor_encoding
        self.frame_rate_hz = float(frame_rate_hz)
        self.iso_speed_mbps = iso_speed_mbps
        self.dma_buffers = dma_buffers
        self.library_names = tuple(library_names)
        self.library = library
        self.reset_on_open = reset_on_open
        self.max_consecutive_errors = max_consecutive_errors
        self.feature_mode = feature_mode
        self.features = dict(features or {})
        self.bayer_pattern = bayer_pattern
        self.source = "firefly2" if guid is None else f"firefly2:{guid:016x}"
        self.description = self.source
        self.feature_values: dict[str, Any] = {}
        self.stats = {"dequeue_errors": 0, "corrupt_frames": 0, "reopens": 0, "flushed": 0}
        self._lib: Any = None
        self._context: Any = None
        self._camera: Any = None
        self._capturing = False
        self._transmitting = False
        self._errors_in_a_row = 0

    def _check(self, err: int, what: str) -> None:
        if err != DC1394_SUCCESS:
            raise HardwareError(f"camera {self.description}: {what} failed: "
                                f"{error_text(self._lib, err)}")

    def open(self) -> None:
        self._lib = self.library if self.library is not None else load_library(self.library_names)
        self._context = self._lib.dc1394_new()
        if not self._context:
            raise HardwareError(f"camera {self.source}: dc1394_new failed (no IEEE 1394 stack: "
                                f"is the firewire-ohci kernel module loaded?)")
        try:
            found = enumerate_guids(self._lib, self._context)
            if not found:
                raise HardwareError(f"camera {self.source}: libdc1394 found no IEEE 1394 camera "
                                    f"(is the FireFly2 plugged in, and /dev/fw* readable by this "
                                    f"user?)")
            guids = [guid for guid, _ in found]
            guid = guids[0] if self.guid is None else self.guid
            if guid not in guids:
                raise HardwareError(f"camera {self.source}: no camera with GUID {guid:016x} "
                                    f"(found: {', '.join(f'{g:016x}' for g in guids)})")
            camera = self._lib.dc1394_camera_new(self._context, guid)
            if not camera:
                raise HardwareError(f"camera {self.source}: dc1394_camera_new({guid:016x}) failed")
            self._camera = camera
            info = camera.contents
            names = " ".join(n.decode("ascii", "replace") for n in (info.vendor, info.model) if n)
            self.description = f"{self.source} ({names or 'unknown model'}, GUID {guid:016x})"
            if self.reset_on_open:
                self._check(self._lib.dc1394_reset_bus(camera), "resetting the IEEE 1394 bus")
            # a camera left streaming by a crashed run takes no new mode until it stops
            self._check(self._lib.dc1394_video_set_transmission(camera, DC1394_OFF),
                        "stopping a previous ISO transmission")
            self._check(self._lib.dc1394_video_set_operation_mode(
                camera, DC1394_OPERATION_MODE_LEGACY), "setting the 1394a operation mode")
            self._check(self._lib.dc1394_video_set_iso_speed(
                camera, DC1394_ISO_SPEED[self.iso_speed_mbps]),
                f"setting ISO speed {self.iso_speed_mbps} Mb/s")
            self._check_supported(camera)
            self._check(self._lib.dc1394_video_set_mode(camera, self.mode_id),
                        f"setting video mode {self.video_mode} ({self.mode_id})")
            rate_id = DC1394_FRAMERATE_1_875 + FRAME_RATES_HZ.index(self.frame_rate_hz)
            self._check(self._lib.dc1394_video_set_framerate(camera, rate_id),
                        f"setting frame rate {self.frame_rate_hz:g} Hz")
            self._set_features(camera)
        except BaseException:
            self.close()
            raise
        log.info("camera %s opened; features %s", self.description, self.feature_values)

    def _check_supported(self, camera: Any) -> None:
        modes = VideoModes()
        self._check(self._lib.dc1394_video_get_supported_modes(camera, ctypes.byref(modes)),
                    "querying the supported video modes")
        supported = [int(modes.modes[i]) for i in range(min(modes.num, len(modes.modes)))]
        if self.mode_id not in supported:
            names = [name for name, spec in VIDEO_MODES.items() if spec[0] in supported]
            raise HardwareError(f"camera {self.description}: video mode {self.video_mode} is not "
                                f"supported (driver.video_mode; this camera has "
                                f"{', '.join(names) or 'none the driver knows'})")
        rates = FrameRates()
        self._check(self._lib.dc1394_video_get_supported_framerates(camera, self.mode_id,
                                                                    ctypes.byref(rates)),
                    f"querying the frame rates of {self.video_mode}")
        hz = [FRAME_RATES_HZ[int(rates.framerates[i]) - DC1394_FRAMERATE_1_875]
              for i in range(min(rates.num, len(rates.framerates)))
              if 0 <= int(rates.framerates[i]) - DC1394_FRAMERATE_1_875 < len(FRAME_RATES_HZ)]
        if self.frame_rate_hz not in hz:
            raise HardwareError(f"camera {self.description}: {self.frame_rate_hz:g} Hz is not "
                                f"supported in {self.video_mode} (driver.frame_rate_hz; this "
                                f"camera has {', '.join(f'{r:g}' for r in hz) or 'none'})")

    def _set_features(self, camera: Any) -> None:
        mode = DC1394_FEATURE_MODE_MANUAL if self.feature_mode == "manual" \
            else DC1394_FEATURE_MODE_AUTO
        for name, feature in FEATURES.items():
            self._check(self._lib.dc1394_feature_set_mode(camera, feature, mode),
                        f"setting {name} to {self.feature_mode}")
            value = self.features.get(name)
            if name == "white_balance":
                if value is not None:
                    u_b, v_r = (int(v) for v in value)
                    self._check(self._lib.dc1394_feature_whitebalance_set_value(camera, u_b, v_r),
                                f"setting white balance to {u_b}, {v_r}")
                u_b, v_r = ctypes.c_uint32(), ctypes.c_uint32()
                self._check(self._lib.dc1394_feature_whitebalance_get_value(
                    camera, ctypes.byref(u_b), ctypes.byref(v_r)), "reading the white balance")
                self.feature_values[name] = (int(u_b.value), int(v_r.value))
            else:
                if value is not None:
                    self._check(self._lib.dc1394_feature_set_value(camera, feature, int(value)),
                                f"setting {name} to {int(value)}")
                read = ctypes.c_uint32()
                self._check(self._lib.dc1394_feature_get_value(camera, feature,
                                                               ctypes.byref(read)),
                            f"reading {name}")
                self.feature_values[name] = int(read.value)
            if value is not None and self.feature_values[name] != (
                    tuple(int(v) for v in value) if name == "white_balance" else int(value)):
                raise HardwareError(f"camera {self.description}: {name} was set to {value} but "
                                    f"reads back {self.feature_values[name]} (out of the "
                                    f"camera's range?)")

    def start(self) -> None:
        if self._camera is None:
            raise HardwareError(f"camera {self.source}: start() before open()")
        self._check(self._lib.dc1394_capture_setup(self._camera, self.dma_buffers,
                                                   DC1394_CAPTURE_FLAGS_DEFAULT),
                    f"dc1394_capture_setup with {self.dma_buffers} DMA buffers")
        self._capturing = True
        self._check(self._lib.dc1394_video_set_transmission(self._camera, DC1394_ON),
                    "starting ISO transmission")
        self._transmitting = True
        self._errors_in_a_row = 0

    def _dequeue(self) -> Any:
        """One frame pointer from the ring (POLL), or a null pointer; raises on an error."""
        frame_ptr = ctypes.POINTER(VideoFrame)()
        self._check(self._lib.dc1394_capture_dequeue(self._camera, DC1394_CAPTURE_POLICY_POLL,
                                                     ctypes.byref(frame_ptr)),
                    "dc1394_capture_dequeue")
        return frame_ptr

    def _error(self, what: str) -> None:
        """Count a failed dequeue or corrupt frame; reopen after too many in a row."""
        self._errors_in_a_row += 1
        log.warning("camera %s: %s (%d in a row)", self.description, what, self._errors_in_a_row)
        if self._errors_in_a_row < self.max_consecutive_errors:
            return
        log.error("camera %s: %d errors in a row: reopening it", self.description,
                  self._errors_in_a_row)
        self.stats["reopens"] += 1
        self.close()
        try:
            self.open()
            self.start()
        except HardwareError as e:
            self.close()
            raise HardwareError(f"camera {self.source}: reopening after "
                                f"{self.max_consecutive_errors} errors in a row failed: {e}") from e

    def grab(self, timeout_s: float) -> Frame | None:
        if not self._capturing:
            raise HardwareError(f"camera {self.description}: grab() while not started")
        fd = self._lib.dc1394_capture_get_fileno(self._camera)
        if fd >= 0:
            readable, _, _ = select.select([fd], [], [], max(timeout_s, 0.0))
            if not readable:
                return None
        try:
            frame_ptr = self._dequeue()
        except HardwareError as e:
            self.stats["dequeue_errors"] += 1
            self._error(str(e))
            return None
        if not frame_ptr:
            if fd < 0:  # no descriptor to wait on: do not spin on POLL
                time.sleep(min(max(timeout_s, 0.0), 0.005))
            return None
        try:
            if self._lib.dc1394_capture_is_frame_corrupt(self._camera, frame_ptr) == DC1394_TRUE:
                self.stats["corrupt_frames"] += 1
                corrupt = True
            else:
                corrupt = False
                frame = self._copy(frame_ptr.contents)
        finally:
            self._check(self._lib.dc1394_capture_enqueue(self._camera, frame_ptr),
                        "dc1394_capture_enqueue")
        if corrupt:
            self._error("a corrupt frame (dropped)")
            return None
        self._errors_in_a_row = 0
        return frame

    def flush(self) -> int:
        """Give every frame waiting in the DMA ring back unread; returns how many."""
        if not self._capturing:
            return 0
        flushed = 0
        for _ in range(self.dma_buffers):
            frame_ptr = self._dequeue()
            if not frame_ptr:
                break
            self._check(self._lib.dc1394_capture_enqueue(self._camera, frame_ptr),
                        "dc1394_capture_enqueue")
            flushed += 1
        self.stats["flushed"] += flushed
        return flushed

    def _copy(self, frame: VideoFrame) -> Frame:
        width, height = int(frame.size[0]), int(frame.size[1])
        stride = int(frame.stride)
        bytes_per_pixel = {"uyvy": 2, "rgb8": 3, "mono8": 1}[self.sensor_encoding]
        if width <= 0 or height <= 0 or stride < width * bytes_per_pixel:
            raise HardwareError(f"camera {self.description}: frame of {width}x{height}, "
                                f"stride {stride}, does not fit mode {self.video_mode}")
        raw = ctypes.string_at(frame.image, stride * height)
        rows = np.frombuffer(raw, dtype=np.uint8).reshape(height, stride)
        pixels = rows[:, :width * bytes_per_pixel].reshape(height, width, bytes_per_pixel)
        if self.sensor_encoding == "uyvy" and frame.yuv_byte_order == DC1394_BYTE_ORDER_YUYV:
            pixels = pixels[:, :, ::-1]  # Y0 U | Y1 V -> U Y0 | V Y1
        elif self.sensor_encoding == "mono8":
            pixels = debayer(pixels[:, :, 0], self.bayer_pattern)
        stamp = int(frame.timestamp) + _wall_to_monotonic_us()
        return Frame(np.ascontiguousarray(pixels), self.encoding, camera_utime=stamp,
                     frame_id=int(frame.id), frames_behind=int(frame.frames_behind))
    def stop(self) -> None:
        if self._camera is None:
            return
        if self._transmitting:
            self._transmitting = False
            err = self._lib.dc1394_video_set_transmission(self._camera, DC1394_OFF)
            if err != DC1394_SUCCESS:
                log.error("camera %s: stopping ISO transmission failed: %s", self.description,
                          error_text(self._lib, err))
        if self._capturing:
            self._capturing = False
            err = self._lib.dc1394_capture_stop(self._camera)
            if err != DC1394_SUCCESS:
                log.error("camera %s: dc1394_capture_stop failed: %s", self.description,
                          error_text(self._lib, err))

    def close(self) -> None:
        self.stop()
        if self._camera is not None:
            self._lib.dc1394_camera_free(self._camera)
            self._camera = None
        if self._context is not None:
            self._lib.dc1394_free(self._context)
            self._context = None
