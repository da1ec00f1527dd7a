"""``firefly2``: the robot's FireFly2 on IEEE 1394, through libdc1394 v2 (:mod:`hardware_driver.dc1394`).

Capture follows libdc1394's own example order: ``dc1394_new``,
``dc1394_camera_enumerate``, ``dc1394_camera_new``, operation mode, ISO speed,
video mode, frame rate, ``dc1394_capture_setup`` (DMA ring of ``dma_buffers``),
``dc1394_video_set_transmission(ON)``; then per frame ``dc1394_capture_dequeue``
(after ``select`` on the capture file descriptor, for a timeout) and
``dc1394_capture_enqueue`` once the pixels are copied; finally transmission
OFF, ``dc1394_capture_stop``, ``dc1394_camera_free``, ``dc1394_free``.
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
    DC1394_BYTE_ORDER_YUYV,
    DC1394_CAPTURE_FLAGS_DEFAULT,
    DC1394_CAPTURE_POLICY_POLL,
    DC1394_FRAMERATE_1_875,
    DC1394_ISO_SPEED,
    DC1394_OFF,
    DC1394_ON,
    DC1394_OPERATION_MODE_LEGACY,
    DC1394_SUCCESS,
    LIBRARY_NAMES,
    VideoFrame,
    enumerate_guids,
    error_text,
    load_library,
)
from lexlcm.errors import HardwareError

log = logging.getLogger(__name__)

__all__ = ["FireFly2Camera"]


class FireFly2Camera(Camera):
    """The robot's Point Grey FireFly2 (any IIDC camera, really) through libdc1394.

    Args:
        guid: the camera's 64-bit GUID; None takes the first camera found.
        video_mode: a key of :data:`hardware_driver.config.VIDEO_MODES`.
        frame_rate_hz: one of :data:`hardware_driver.config.FRAME_RATES_HZ`.
        iso_speed_mbps: 100, 200, 400 or 800.
        dma_buffers: frames in the DMA ring.
        library_names: shared-library names to try (tests point this at a missing one).
    """

    def __init__(self, *, guid: int | None = None, video_mode: str = "320x240_yuv422",
                 frame_rate_hz: float = 30.0, iso_speed_mbps: int = 400, dma_buffers: int = 8,
                 library_names: Sequence[str] = LIBRARY_NAMES):
        if video_mode not in VIDEO_MODES:
            raise ValueError(f"unknown video mode {video_mode!r} (known: {', '.join(VIDEO_MODES)})")
        if frame_rate_hz not in FRAME_RATES_HZ:
            raise ValueError(f"frame_rate_hz must be one of {FRAME_RATES_HZ}, got {frame_rate_hz}")
        if iso_speed_mbps not in DC1394_ISO_SPEED:
            raise ValueError(f"iso_speed_mbps must be one of {tuple(DC1394_ISO_SPEED)}")
        self.guid = guid
        self.video_mode = video_mode
        self.mode_id, self.width, self.height, self.encoding = VIDEO_MODES[video_mode]
        self.frame_rate_hz = float(frame_rate_hz)
        self.iso_speed_mbps = iso_speed_mbps
        self.dma_buffers = dma_buffers
        self.library_names = tuple(library_names)
        self.source = "firefly2" if guid is None else f"firefly2:{guid:016x}"
        self.description = self.source
        self._lib: Any = None
        self._context: Any = None
        self._camera: Any = None
        self._capturing = False
        self._transmitting = False

    def _check(self, err: int, what: str) -> None:
        if err != DC1394_SUCCESS:
            raise HardwareError(f"camera {self.description}: {what} failed: "
                                f"{error_text(self._lib, err)}")

    def open(self) -> None:
        self._lib = load_library(self.library_names)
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
            self._check(self._lib.dc1394_video_set_operation_mode(
                camera, DC1394_OPERATION_MODE_LEGACY), "setting the 1394a operation mode")
            self._check(self._lib.dc1394_video_set_iso_speed(
                camera, DC1394_ISO_SPEED[self.iso_speed_mbps]),
                f"setting ISO speed {self.iso_speed_mbps} Mb/s")
            self._check(self._lib.dc1394_video_set_mode(camera, self.mode_id),
                        f"setting video mode {self.video_mode} ({self.mode_id})")
            rate_id = DC1394_FRAMERATE_1_875 + FRAME_RATES_HZ.index(self.frame_rate_hz)
            self._check(self._lib.dc1394_video_set_framerate(camera, rate_id),
                        f"setting frame rate {self.frame_rate_hz:g} Hz")
        except BaseException:
            self.close()
            raise
        log.info("camera %s opened", self.description)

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

    def grab(self, timeout_s: float) -> Frame | None:
        if not self._capturing:
            raise HardwareError(f"camera {self.description}: grab() while not started")
        fd = self._lib.dc1394_capture_get_fileno(self._camera)
        if fd >= 0:
            readable, _, _ = select.select([fd], [], [], max(timeout_s, 0.0))
            if not readable:
                return None
        frame_ptr = ctypes.POINTER(VideoFrame)()
        self._check(self._lib.dc1394_capture_dequeue(self._camera, DC1394_CAPTURE_POLICY_POLL,
                                                     ctypes.byref(frame_ptr)),
                    "dc1394_capture_dequeue")
        if not frame_ptr:
            if fd < 0:  # no descriptor to wait on: do not spin on POLL
                time.sleep(min(max(timeout_s, 0.0), 0.005))
            return None
        try:
            return self._copy(frame_ptr.contents)
        finally:
            self._check(self._lib.dc1394_capture_enqueue(self._camera, frame_ptr),
                        "dc1394_capture_enqueue")

    def _copy(self, frame: VideoFrame) -> Frame:
        width, height = int(frame.size[0]), int(frame.size[1])
        stride = int(frame.stride)
        bytes_per_pixel = 2 if self.encoding == "uyvy" else 3
        if width <= 0 or height <= 0 or stride < width * bytes_per_pixel:
            raise HardwareError(f"camera {self.description}: frame of {width}x{height}, "
                                f"stride {stride}, does not fit mode {self.video_mode}")
        raw = ctypes.string_at(frame.image, stride * height)
        rows = np.frombuffer(raw, dtype=np.uint8).reshape(height, stride)
        pixels = rows[:, :width * bytes_per_pixel].reshape(height, width, bytes_per_pixel)
        if self.encoding == "uyvy" and frame.yuv_byte_order == DC1394_BYTE_ORDER_YUYV:
            pixels = pixels[:, :, ::-1]  # Y0 U | Y1 V -> U Y0 | V Y1
        return Frame(np.ascontiguousarray(pixels), self.encoding,
                     camera_utime=int(frame.timestamp), frame_id=int(frame.id),
                     frames_behind=int(frame.frames_behind))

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
