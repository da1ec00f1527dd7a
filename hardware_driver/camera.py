"""Camera sources behind one small interface, and their frames as ``camera_frame_t``.

Sources (the ``driver.camera`` value or ``--camera``):

``firefly2`` / ``firefly2:GUID``
    The robot's Point Grey FireFly2 on IEEE 1394, through libdc1394 v2
    (:mod:`hardware_driver.dc1394`); frames are ``uyvy`` (the paper's
    320x240 YUV422 mode) and stamped by the IEEE 1394 stack.
``images:GLOB``
    A recorded sequence: every file matching GLOB, in sorted name order, read
    with ``cv2.imread`` and paced at the configured frame rate; ``rgb8``.
``v4l2:N``
    ``/dev/videoN`` through opencv's V4L2 backend (a USB stand-in for the
    FireFly2, which opencv cannot open: it has no IEEE 1394 backend); ``rgb8``.

Every camera is used in this order: ``open()``, ``start()``, any number of
``grab(timeout_s)``, ``stop()``, ``close()`` (``with camera:`` does the first
two and the last two).
"""

from __future__ import annotations

import glob
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from lexlcm.bus.conversions import image_to_msg, now_utime
from lexlcm.errors import HardwareError
from lexlcm.msgs import camera_frame_t

__all__ = ["Frame", "Camera", "ImageSequenceCamera", "V4L2Camera", "CameraExhausted",
           "open_camera", "frame_to_msg", "FrameSequencer"]


@dataclass(frozen=True)
class Frame:
    """One frame as the camera delivered it.

    Attributes:
        pixels: ``(H, W, 3)`` uint8 RGB for ``rgb8``, ``(H, W, 2)`` uint8
            U Y0 V Y1 pairs for ``uyvy``.
        encoding: ``"rgb8"`` or ``"uyvy"``.
        camera_utime: capture time on the camera's clock, microseconds.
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


def _fit(rgb: np.ndarray, width: int | None, height: int | None) -> np.ndarray:
    if width is None or height is None or rgb.shape[:2] == (height, width):
        return rgb
    import cv2

    return cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)


class ImageSequenceCamera(Camera):
    """Replays the images matching a glob, in sorted order, at ``frame_rate_hz``.

    Args:
        pattern: a glob (``recordings/run1/*.png``).
        frame_rate_hz: delivery pace; the camera clock advances one period per image.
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
        frame = Frame(rgb, "rgb8", camera_utime=round(self._count * period * 1e6),
                      frame_id=index, frames_behind=behind)
        self._count += 1
        return frame

    def _read(self, path: str) -> np.ndarray:
        import cv2

        bgr = cv2.imread(path, cv2.IMREAD_COLOR)
        if bgr is None:
            raise HardwareError(f"camera {self.source}: cannot read image {path!r}")
        rgb = np.ascontiguousarray(_fit(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
                                        self.width, self.height))
        rgb.flags.writeable = False  # shared by every replay of this image
        return rgb

    def stop(self) -> None:
        self._running = False

    def close(self) -> None:
        self.stop()
        self._cache.clear()
        self._cached_bytes = 0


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
        stamp_ms = self._capture.get(cv2.CAP_PROP_POS_MSEC)
        utime = round(stamp_ms * 1000) if stamp_ms and stamp_ms > 0 else time.monotonic_ns() // 1000
        rgb = np.ascontiguousarray(_fit(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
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


def open_camera(source: str, config: Any) -> Camera:
    """The camera for a source string (not yet opened).

    Args:
        source: ``firefly2``, ``firefly2:GUID`` (hex), ``images:GLOB`` or ``v4l2:N``.
        config: a :class:`hardware_driver.config.DriverConfig` (frame rate, sizes, mode).

    Raises:
        HardwareError: an unknown source kind or a malformed argument.
    """
    kind, _, argument = source.partition(":")
    if kind == "images":
        if not argument:
            raise HardwareError("camera 'images:' needs a glob, e.g. images:recording/*.png")
        return ImageSequenceCamera(argument, frame_rate_hz=config.frame_rate_hz,
                                   loop=config.images_loop, width=config.image_width,
                                   height=config.image_height)
    if kind == "v4l2":
        try:
            index = int(argument or "0")
        except ValueError as e:
            raise HardwareError(f"camera {source!r}: expected v4l2:N with a device number") from e
        return V4L2Camera(index, frame_rate_hz=config.frame_rate_hz, width=config.image_width,
                          height=config.image_height)
    if kind == "firefly2":
        from hardware_driver.dc1394 import FireFly2Camera

        guid = None
        if argument:
            try:
                guid = int(argument, 16)
            except ValueError as e:
                raise HardwareError(f"camera {source!r}: expected firefly2:GUID with a hex GUID "
                                    f"(e.g. firefly2:00b09d0100a1b2c3)") from e
        return FireFly2Camera(guid=guid, video_mode=config.video_mode,
                              frame_rate_hz=config.frame_rate_hz,
                              iso_speed_mbps=config.iso_speed_mbps,
                              dma_buffers=config.dma_buffers)
    raise HardwareError(f"unknown camera source {source!r} (known: firefly2, firefly2:GUID, "
                        f"images:GLOB, v4l2:N)")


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
