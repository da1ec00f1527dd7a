"""The FireFly2 on IEEE 1394 through libdc1394 v2, by ctypes (no compiled extension).

Debian ships the library as ``libdc1394-25`` (``libdc1394.so.25``, version 2.2.x).
The structures below mirror ``<dc1394/camera.h>`` and ``<dc1394/video.h>`` of
libdc1394 2.2.6 on x86-64 (LP64: pointers and ``uint64_t`` 8 bytes, enums 4);
``tests/hardware/test_dc1394.py`` checks every offset against the numbers that
``offsetof`` gives with the real header.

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
from lexlcm.errors import HardwareError

log = logging.getLogger(__name__)

__all__ = ["LIBRARY_NAMES", "load_library", "enumerate_cameras", "FireFly2Camera",
           "VideoFrame", "CameraStruct", "CameraId", "CameraList"]

#: Names tried in order by :func:`load_library`.
LIBRARY_NAMES: tuple[str, ...] = ("libdc1394.so.25", "libdc1394.so")

# --- constants (types.h, video.h, capture.h, log.h)
DC1394_SUCCESS = 0
DC1394_OFF, DC1394_ON = 0, 1
DC1394_VIDEO_MODE_320x240_YUV422 = 65
DC1394_FRAMERATE_1_875 = 32            # then 3.75, 7.5, 15, 30, 60, 120, 240 (+1 each)
DC1394_ISO_SPEED = {100: 0, 200: 1, 400: 2, 800: 3}
DC1394_OPERATION_MODE_LEGACY = 480     # the FireFly2 is an IEEE 1394a camera
DC1394_CAPTURE_POLICY_POLL = 673       # DC1394_CAPTURE_POLICY_WAIT = 672
DC1394_CAPTURE_FLAGS_DEFAULT = 0x00000004
DC1394_BYTE_ORDER_UYVY, DC1394_BYTE_ORDER_YUYV = 800, 801
DC1394_VIDEO_MODE_FORMAT7_NUM = 8


class CameraId(ctypes.Structure):
    """``dc1394camera_id_t``."""

    _fields_ = [("unit", ctypes.c_uint16), ("guid", ctypes.c_uint64)]


class CameraList(ctypes.Structure):
    """``dc1394camera_list_t``."""

    _fields_ = [("num", ctypes.c_uint32), ("ids", ctypes.POINTER(CameraId))]


class CameraStruct(ctypes.Structure):
    """``dc1394camera_t`` (read for the vendor and model names)."""

    _fields_ = [
        ("guid", ctypes.c_uint64),
        ("unit", ctypes.c_int),
        ("unit_spec_ID", ctypes.c_uint32),
        ("unit_sw_version", ctypes.c_uint32),
        ("unit_sub_sw_version", ctypes.c_uint32),
        ("command_registers_base", ctypes.c_uint32),
        ("unit_directory", ctypes.c_uint32),
        ("unit_dependent_directory", ctypes.c_uint32),
        ("advanced_features_csr", ctypes.c_uint64),
        ("PIO_control_csr", ctypes.c_uint64),
        ("SIO_control_csr", ctypes.c_uint64),
        ("strobe_control_csr", ctypes.c_uint64),
        ("format7_csr", ctypes.c_uint64 * DC1394_VIDEO_MODE_FORMAT7_NUM),
        ("iidc_version", ctypes.c_int),
        ("vendor", ctypes.c_char_p),
        ("model", ctypes.c_char_p),
        ("vendor_id", ctypes.c_uint32),
        ("model_id", ctypes.c_uint32),
        ("bmode_capable", ctypes.c_int),
        ("one_shot_capable", ctypes.c_int),
        ("multi_shot_capable", ctypes.c_int),
        ("can_switch_on_off", ctypes.c_int),
        ("has_vmode_error_status", ctypes.c_int),
        ("has_feature_error_status", ctypes.c_int),
        ("max_mem_channel", ctypes.c_int),
        ("flags", ctypes.c_uint32),
    ]


class VideoFrame(ctypes.Structure):
    """``dc1394video_frame_t``."""

    _fields_ = [
        ("image", ctypes.POINTER(ctypes.c_ubyte)),
        ("size", ctypes.c_uint32 * 2),            # [width, height]
        ("position", ctypes.c_uint32 * 2),
        ("color_coding", ctypes.c_int),
        ("color_filter", ctypes.c_int),
        ("yuv_byte_order", ctypes.c_uint32),
        ("data_depth", ctypes.c_uint32),
        ("stride", ctypes.c_uint32),
        ("video_mode", ctypes.c_int),
        ("total_bytes", ctypes.c_uint64),
        ("image_bytes", ctypes.c_uint32),
        ("padding_bytes", ctypes.c_uint32),
        ("packet_size", ctypes.c_uint32),
        ("packets_per_frame", ctypes.c_uint32),
        ("timestamp", ctypes.c_uint64),           # microseconds, set by the 1394 stack
        ("frames_behind", ctypes.c_uint32),
        ("camera", ctypes.POINTER(CameraStruct)),
        ("id", ctypes.c_uint32),                  # position in the DMA ring
        ("allocated_image_bytes", ctypes.c_uint64),
        ("little_endian", ctypes.c_int),
        ("data_in_padding", ctypes.c_int),
    ]


def _prototype(lib: Any) -> Any:
    vp, c_int, u32 = ctypes.c_void_p, ctypes.c_int, ctypes.c_uint32
    cam = ctypes.POINTER(CameraStruct)
    table = {
        "dc1394_new": ([], vp),
        "dc1394_free": ([vp], None),
        "dc1394_camera_enumerate": ([vp, ctypes.POINTER(ctypes.POINTER(CameraList))], c_int),
        "dc1394_camera_free_list": ([ctypes.POINTER(CameraList)], None),
        "dc1394_camera_new": ([vp, ctypes.c_uint64], cam),
        "dc1394_camera_free": ([cam], None),
        "dc1394_video_set_operation_mode": ([cam, c_int], c_int),
        "dc1394_video_set_iso_speed": ([cam, c_int], c_int),
        "dc1394_video_set_mode": ([cam, c_int], c_int),
        "dc1394_video_set_framerate": ([cam, c_int], c_int),
        "dc1394_capture_setup": ([cam, u32, u32], c_int),
        "dc1394_capture_stop": ([cam], c_int),
        "dc1394_capture_get_fileno": ([cam], c_int),
        "dc1394_capture_dequeue": ([cam, c_int, ctypes.POINTER(ctypes.POINTER(VideoFrame))],
                                   c_int),
        "dc1394_capture_enqueue": ([cam, ctypes.POINTER(VideoFrame)], c_int),
        "dc1394_video_set_transmission": ([cam, c_int], c_int),
        "dc1394_error_get_string": ([c_int], ctypes.c_char_p),
    }
    for name, (argtypes, restype) in table.items():
        function = getattr(lib, name)
        function.argtypes = argtypes
        function.restype = restype
    return lib


def load_library(names: Sequence[str] = LIBRARY_NAMES) -> Any:
    """Load libdc1394 and declare the prototypes used here.

    Raises:
        HardwareError: none of ``names`` can be loaded (with the package to install).
    """
    errors = []
    for name in names:
        try:
            lib = ctypes.CDLL(name)
        except OSError as e:
            errors.append(str(e))
            continue
        try:
            return _prototype(lib)
        except AttributeError as e:
            raise HardwareError(f"{name} lacks a libdc1394 v2 function ({e}); "
                                f"install libdc1394-25") from e
    raise HardwareError(f"libdc1394 is not installed ({'; '.join(errors)}): "
                        f"install the Debian package libdc1394-25")


def _error_text(lib: Any, err: int) -> str:
    text = lib.dc1394_error_get_string(err)
    return f"{text.decode('ascii', 'replace') if text else 'unknown error'} ({err})"


def _enumerate(lib: Any, context: Any) -> list[tuple[int, int]]:
    camera_list = ctypes.POINTER(CameraList)()
    err = lib.dc1394_camera_enumerate(context, ctypes.byref(camera_list))
    if err != DC1394_SUCCESS:
        raise HardwareError(f"libdc1394: dc1394_camera_enumerate failed: {_error_text(lib, err)}")
    if not camera_list:
        return []
    try:
        entries = camera_list.contents
        return [(int(entries.ids[i].guid), int(entries.ids[i].unit)) for i in range(entries.num)]
    finally:
        lib.dc1394_camera_free_list(camera_list)


def enumerate_cameras(names: Sequence[str] = LIBRARY_NAMES) -> list[tuple[int, int]]:
    """``(guid, unit)`` of every IIDC camera libdc1394 finds (an empty list without cameras).

    Raises:
        HardwareError: the library is missing or cannot be initialised.
    """
    lib = load_library(names)
    context = lib.dc1394_new()
    if not context:
        raise HardwareError("libdc1394: dc1394_new failed (no IEEE 1394 stack on this machine?)")
    try:
        return _enumerate(lib, context)
    finally:
        lib.dc1394_free(context)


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
                                f"{_error_text(self._lib, err)}")

    def open(self) -> None:
        self._lib = load_library(self.library_names)
        self._context = self._lib.dc1394_new()
        if not self._context:
            raise HardwareError(f"camera {self.source}: dc1394_new failed (no IEEE 1394 stack: "
                                f"is the firewire-ohci kernel module loaded?)")
        try:
            found = _enumerate(self._lib, self._context)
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
                          _error_text(self._lib, err))
        if self._capturing:
            self._capturing = False
            err = self._lib.dc1394_capture_stop(self._camera)
            if err != DC1394_SUCCESS:
                log.error("camera %s: dc1394_capture_stop failed: %s", self.description,
                          _error_text(self._lib, err))

    def close(self) -> None:
        self.stop()
        if self._camera is not None:
            self._lib.dc1394_camera_free(self._camera)
            self._camera = None
        if self._context is not None:
            self._lib.dc1394_free(self._context)
            self._context = None
