"""The camera interface: :class:`Camera`, its :class:`Frame`, and frames as ``camera_frame_t``.

Every camera is used in this order: ``open()``, ``start()``, any number of
``grab(timeout_s)``, ``stop()``, ``close()`` (``with camera:`` does the first
two and the last two). The backends live in modules of their own, each
importing only this one:

:mod:`hardware_driver.camera_firefly2`
    the robot's FireFly2 on IEEE 1394, over the ctypes layer
    :mod:`hardware_driver.dc1394`;
:mod:`hardware_driver.camera_images`
    a recorded image sequence;
:mod:`hardware_driver.camera_v4l2`
    a V4L2 device through opencv.

:func:`hardware_driver.camera_sources.open_camera` picks one from a source string.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from lexlcm.bus.conversions import image_to_msg, now_utime
from lexlcm.errors import HardwareError
from lexlcm.msgs import camera_frame_t

__all__ = ["Frame", "Camera", "CameraExhausted", "fit_size", "frame_to_msg", "FrameSequencer"]

@dataclass(frozen=True)
class Frame:
    """One frame as the camera delivered it.

    Attributes:
        pixels: ``(H, W, 3)`` uint8 RGB for ``rgb8``, ``(H, W, 2)`` uint8
            U Y0 V Y1 pairs for ``uyvy``.
        encoding: ``"rgb8"`` or ``"uyvy"``.
        camera_utime: capture time on the host's monotonic clock
            (``time.monotonic``), microseconds, for every backend.
        frame_id: the source's own id of the frame (libdc1394: ring-buffer
            position; images: index in the sequence; v4l2: a counter).
        frames_behind: frames captured after this one and still waiting in the
            source's buffer (how far the reader lags).
    """

    pixels: np.ndarray
    encoding: str
    camera_utime: int
    frame_id: int
    frames_behind: int = 0

    @property
    def height(self) -> int:
        return int(self.pixels.shape[0])

    @property
    def width(self) -> int:
        return int(self.pixels.shape[1])


class CameraExhausted(HardwareError):
    """An ``images:`` sequence without looping has delivered its last image."""


class Camera(ABC):
    """A frame source. Call ``open``, ``start``, ``grab``..., ``stop``, ``close`` in that order.

    Attributes:
        source: the source string it was made from (for messages).
        frame_rate_hz: nominal frame rate.
        encoding: ``"rgb8"`` or ``"uyvy"``.
    """

    source: str = ""
    frame_rate_hz: float = 30.0
    encoding: str = "rgb8"

    @abstractmethod
    def open(self) -> None:
        """Find and configure the device (raises HardwareError with the reason)."""

    @abstractmethod
    def start(self) -> None:
        """Start capturing."""

    @abstractmethod
    def grab(self, timeout_s: float) -> Frame | None:
        """The next frame, waiting at most ``timeout_s``; None if none came in time."""

    @abstractmethod
    def stop(self) -> None:
        """Stop capturing (idempotent)."""

    @abstractmethod
    def close(self) -> None:
        """Release the device (idempotent; stops first if needed)."""

    def flush(self) -> int:
        """Drop the frames already captured, so the next ``grab`` returns one taken after this call.

        Returns the number dropped. A backend without a frame buffer it can
        drain without blocking keeps this default, which drops nothing.
        """
        return 0

    def __enter__(self) -> "Camera":
        self.open()
        try:
            self.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: Any) -> None:
        try:
            self.stop()
        finally:
            self.close()


def fit_size(rgb: np.ndarray, width: int | None, height: int | None) -> np.ndarray:
    """``rgb`` resized to ``width`` x ``height`` (INTER_AREA), or itself if it fits or a size is None."""
    if width is None or height is None or rgb.shape[:2] == (height, width):
        return rgb
    import cv2

    return cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)



def frame_to_msg(frame: Frame, *, frame_seq: int, trial_id: int = -1) -> camera_frame_t:
    """A :class:`Frame` as a ``camera_frame_t`` (rgb8 through :func:`lexlcm.bus.conversions.image_to_msg`)."""
    if frame.encoding == "rgb8":
        return image_to_msg(frame.pixels, frame_seq=frame_seq, camera_utime=frame.camera_utime,
                            trial_id=trial_id)
    if frame.encoding != "uyvy":
        raise ValueError(f"unknown frame encoding {frame.encoding!r}")
    # lexlcm.bus.conversions has no uyvy writer (only its reader); these are the same
    # fields image_to_msg fills, with 2 bytes per pixel.
    pixels = np.ascontiguousarray(frame.pixels, dtype=np.uint8)
    if pixels.ndim != 3 or pixels.shape[2] != 2:
        raise ValueError(f"a uyvy frame must be (H, W, 2) uint8, got {pixels.shape}")
    msg = camera_frame_t()
    msg.utime = now_utime()
    msg.frame_seq = int(frame_seq)
    msg.camera_utime = int(frame.camera_utime)
    msg.height, msg.width = int(pixels.shape[0]), int(pixels.shape[1])
    msg.stride = msg.width * 2
    msg.trial_id = int(trial_id)
    msg.encoding = "uyvy"
    msg.data = pixels.tobytes()
    msg.size = len(msg.data)
    return msg


class FrameSequencer:
    """Numbers frames for ``camera_frame_t.frame_seq`` so that lost frames leave a gap.

    The first frame gets 0. Each later one gets the previous seq plus the number
    of frame periods between the two camera timestamps, rounded (at least 1),
    so a frame dropped by a full DMA ring shows up as a gap of 2.

    Args:
        frame_rate_hz: the camera's nominal rate.
    """

    def __init__(self, frame_rate_hz: float):
        if frame_rate_hz <= 0:
            raise ValueError(f"frame_rate_hz must be > 0, got {frame_rate_hz}")
        self.period_us = 1e6 / frame_rate_hz
        self.last_seq = -1
        self._last_utime: int | None = None
        self.lost = 0

    def next(self, camera_utime: int) -> int:
        """The seq of a frame with this camera timestamp."""
        if self._last_utime is None:
            step = 1
        else:
            step = max(1, round((camera_utime - self._last_utime) / self.period_us))
        self.lost += step - 1
        self.last_seq += step
        self._last_utime = camera_utime
        return self.last_seq
