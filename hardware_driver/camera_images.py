"""``images:GLOB``: a recorded image sequence as a camera.

Every file matching GLOB, in sorted name order, read with ``cv2.imread`` and
paced at the configured frame rate; frames are ``rgb8`` and stamped with the
time each fell due on the (injected) monotonic clock, one frame period apart.
"""

from __future__ import annotations

import glob
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hardware_driver.camera import Camera, CameraExhausted, Frame, fit_size
from lexlcm.errors import HardwareError

__all__ = ["ImageSequenceCamera"]


class ImageSequenceCamera(Camera):
    """Replays the images matching a glob, in sorted order, at ``frame_rate_hz``.

    Args:
        pattern: a glob (``recordings/run1/*.png``).
        frame_rate_hz: delivery pace; image k is due k periods after ``start()``.
        loop: start again after the last image (else :class:`CameraExhausted`).
        width, height: resize frames to this size if they differ (None: keep).
        clock, sleep: monotonic seconds and a sleep function (injected by tests).
        cache_bytes: decoded images are kept up to this many bytes (a looping
            replay then decodes each file once).
    """

    encoding = "rgb8"

    def __init__(self, pattern: str, *, frame_rate_hz: float = 30.0, loop: bool = True,
                 width: int | None = None, height: int | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], Any] = time.sleep, cache_bytes: int = 64 << 20):
        if frame_rate_hz <= 0:
            raise ValueError(f"frame_rate_hz must be > 0, got {frame_rate_hz}")
        self.source = f"images:{pattern}"
        self.pattern = pattern
        self.frame_rate_hz = float(frame_rate_hz)
        self.loop = loop
        self.width, self.height = width, height
        self.clock, self.sleep = clock, sleep
        self.paths: list[str] = []
        self._count = 0          # frames delivered since start
        self._t0: float | None = None
        self._running = False
        self.cache_bytes = cache_bytes
        self._cache: dict[int, np.ndarray] = {}
        self._cached_bytes = 0

    def open(self) -> None:
        self.paths = sorted(glob.glob(self.pattern))
        if not self.paths:
            raise HardwareError(f"camera {self.source}: no file matches {self.pattern!r}")

    def start(self) -> None:
        if not self.paths:
            raise HardwareError(f"camera {self.source}: start() before open()")
        self._count = 0
        self._t0 = self.clock()
        self._running = True

    def grab(self, timeout_s: float) -> Frame | None:
        if not self._running:
            raise HardwareError(f"camera {self.source}: grab() while not started")
        n = len(self.paths)
        if not self.loop and self._count >= n:
            raise CameraExhausted(f"camera {self.source}: the sequence ended after {n} images")
        period = 1.0 / self.frame_rate_hz
        due = self._t0 + self._count * period
        wait = due - self.clock()
        if wait > timeout_s:
            self.sleep(max(timeout_s, 0.0))
            return None
        if wait > 0:
            self.sleep(wait)
        behind = max(0, int((self.clock() - due) / period))
        index = self._count % n
        rgb = self._cache.get(index)
        if rgb is None:
            rgb = self._read(self.paths[index])
            if self._cached_bytes + rgb.nbytes <= self.cache_bytes:
                # a looping replay decodes each file once
                self._cache[index] = rgb
                self._cached_bytes += rgb.nbytes
        frame = Frame(rgb, "rgb8", camera_utime=round(due * 1e6),
                      frame_id=index, frames_behind=behind)
        self._count += 1
        return frame

    def _read(self, path: str) -> np.ndarray:
        import cv2

        bgr = cv2.imread(path, cv2.IMREAD_COLOR)
        if bgr is None:
            raise HardwareError(f"camera {self.source}: cannot read image {path!r}")
        rgb = np.ascontiguousarray(fit_size(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
                                        self.width, self.height))
        rgb.flags.writeable = False  # shared by every replay of this image
        return rgb

    def flush(self) -> int:
        """Skip the images that fell due before now (the next is the one due next)."""
        if not self._running:
            return 0
        period = 1.0 / self.frame_rate_hz
        due_now = int((self.clock() - self._t0) / period) + 1
        skipped = max(0, due_now - self._count)
        self._count += skipped
        return skipped

    def stop(self) -> None:
        self._running = False

    def close(self) -> None:
        self.stop()
        self._cache.clear()
        self._cached_bytes = 0
