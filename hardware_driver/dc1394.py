"""libdc1394 v2 by ctypes (no compiled extension): constants, structures, prototypes.

Debian ships the library as ``libdc1394-25`` (``libdc1394.so.25``, version 2.2.x).
The structures below mirror ``<dc1394/camera.h>`` and ``<dc1394/video.h>`` of
libdc1394 2.2.6 on x86-64 (LP64: pointers and ``uint64_t`` 8 bytes, enums 4);
``tests/hardware/test_hw_dc1394.py`` checks every offset against the numbers that
``offsetof`` gives with the installed header. This module knows nothing of the
driver's camera interface: :mod:`hardware_driver.camera_firefly2` builds the
FireFly2 backend on it.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from typing import Any

from lexlcm.errors import HardwareError

__all__ = ["LIBRARY_NAMES", "load_library", "enumerate_cameras", "error_text",
           "enumerate_guids", "VideoFrame", "CameraStruct", "CameraId", "CameraList",
           "VideoModes", "FrameRates", "FEATURES", "COLOR_FILTERS"]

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
DC1394_VIDEO_MODE_NUM = 32             # 160x120_YUV444 (64) .. FORMAT7_7 (95)
DC1394_FRAMERATE_NUM = 8
DC1394_TRUE = 1
# --- control.h: features and their modes
DC1394_FEATURE_MODE_MANUAL, DC1394_FEATURE_MODE_AUTO = 736, 737
#: The image features the driver sets (``driver.camera_features`` keys) -> dc1394feature_t.
FEATURES: dict[str, int] = {"brightness": 416, "exposure": 417, "white_balance": 419,
                            "gamma": 422, "shutter": 423, "gain": 424}
#: Bayer tile orders (``driver.bayer_pattern``) -> dc1394color_filter_t.
COLOR_FILTERS: dict[str, int] = {"rggb": 512, "gbrg": 513, "grbg": 514, "bggr": 515}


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


class VideoModes(ctypes.Structure):
    """``dc1394video_modes_t``."""

    _fields_ = [("num", ctypes.c_uint32), ("modes", ctypes.c_int * DC1394_VIDEO_MODE_NUM)]


class FrameRates(ctypes.Structure):
    """``dc1394framerates_t``."""

    _fields_ = [("num", ctypes.c_uint32), ("framerates", ctypes.c_int * DC1394_FRAMERATE_NUM)]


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
        "dc1394_reset_bus": ([cam], c_int),
        "dc1394_capture_is_frame_corrupt": ([cam, ctypes.POINTER(VideoFrame)], c_int),
        "dc1394_video_get_supported_modes": ([cam, ctypes.POINTER(VideoModes)], c_int),
        "dc1394_video_get_supported_framerates": ([cam, c_int, ctypes.POINTER(FrameRates)],
                                                  c_int),
        "dc1394_feature_set_mode": ([cam, c_int, c_int], c_int),
        "dc1394_feature_set_value": ([cam, c_int, u32], c_int),
        "dc1394_feature_get_value": ([cam, c_int, ctypes.POINTER(u32)], c_int),
        "dc1394_feature_whitebalance_set_value": ([cam, u32, u32], c_int),
        "dc1394_feature_whitebalance_get_value": ([cam, ctypes.POINTER(u32),
                                                   ctypes.POINTER(u32)], c_int),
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


def error_text(lib: Any, err: int) -> str:
    text = lib.dc1394_error_get_string(err)
    return f"{text.decode('ascii', 'replace') if text else 'unknown error'} ({err})"


def enumerate_guids(lib: Any, context: Any) -> list[tuple[int, int]]:
    camera_list = ctypes.POINTER(CameraList)()
    err = lib.dc1394_camera_enumerate(context, ctypes.byref(camera_list))
    if err != DC1394_SUCCESS:
        raise HardwareError(f"libdc1394: dc1394_camera_enumerate failed: {error_text(lib, err)}")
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
        return enumerate_guids(lib, context)
    finally:
        lib.dc1394_free(context)


