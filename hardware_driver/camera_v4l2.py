"""``v4l2:N``: ``/dev/videoN`` through opencv's V4L2 backend, as a camera.

A USB stand-in for the FireFly2, which opencv cannot open (it has no IEEE 1394
backend); frames are ``rgb8``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from hardware_driver.camera import Camera, Frame, fit_size
from lexlcm.errors import HardwareError

__all__ = ["V4L2Camera"]


class V4L2Camera(Camera):
    """``/dev/videoN`` through ``cv2.VideoCapture(N, cv2.CAP_V4L2)``.

    Args:
        index: the N of ``/dev/videoN``.
        frame_rate_hz, width, height: requested from the device; frames of
            another size are resized.
    """

    encoding = "rgb8"

    def __init__(self, index: int, *, frame_rate_hz: float = 30.0, width: int = 320,
                 height: int = 240):
        self.source = f"v4l2:{index}"
        self.index = index
        self.frame_rate_hz = float(frame_rate_hz)
        self.width, self.height = width, height
        self._capture: Any = None
        self._count = 0

    def open(self) -> None:
        import cv2

        capture = cv2.VideoCapture(self.index, cv2.CAP_V4L2)
        if not capture.isOpened():
            capture.release()
            raise HardwareError(f"camera {self.source}: opencv cannot open /dev/video{self.index} "
                                f"(no such device, or no permission)")
        capture.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
        capture.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        capture.set(cv2.CAP_PROP_FPS, self.frame_rate_hz)
        self._capture = capture

    def start(self) -> None:
        if self._capture is None:
            raise HardwareError(f"camera {self.source}: start() before open()")
        self._count = 0

    def grab(self, timeout_s: float) -> Frame | None:
        # V4L2 reads block for one frame; opencv offers no per-call timeout.
        import cv2

        if self._capture is None:
            raise HardwareError(f"camera {self.source}: grab() while not open")
        ok, bgr = self._capture.read()
        if not ok or bgr is None:
            return None
        # when read() returns, on the monotonic clock every backend uses (opencv's
        # CAP_PROP_POS_MSEC is on a clock of the kernel's choosing)
        utime = time.monotonic_ns() // 1000
        rgb = np.ascontiguousarray(fit_size(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
                                        self.width, self.height))
        frame = Frame(rgb, "rgb8", camera_utime=utime, frame_id=self._count)
        self._count += 1
        return frame

    def stop(self) -> None:
        pass

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None
