"""The libdc1394 binding: struct layout, a missing library, zero cameras, frame copying.

Only :func:`test_capture_from_a_real_camera` needs a FireFly2 on the bus; it is
skipped (with the reason) on machines without one, such as CI. The tests that
need the library itself (``libdc1394-25``, a system package) are skipped only
when it is not installed.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from hardware_driver import dc1394
from hardware_driver.camera_firefly2 import FireFly2Camera
from hardware_driver.camera_sources import open_camera
from hardware_driver.config import DriverConfig
from lexlcm.errors import HardwareError

pytestmark = pytest.mark.timeout(60)


def _library_present() -> bool:
    try:
        dc1394.load_library()
    except HardwareError:
        return False
    return True


LIBRARY_PRESENT = _library_present()
needs_library = pytest.mark.skipif(
    not LIBRARY_PRESENT, reason="libdc1394-25 is not installed (system dependency: "
                                "apt-get install libdc1394-25)")

#: offsetof() of every dc1394video_frame_t field, printed by a C program compiled against
#: libdc1394 2.2.6's <dc1394/dc1394.h> on x86-64 (sizeof 120).
FRAME_OFFSETS = {
    "image": 0, "size": 8, "position": 16, "color_coding": 24, "color_filter": 28,
    "yuv_byte_order": 32, "data_depth": 36, "stride": 40, "video_mode": 44, "total_bytes": 48,
    "image_bytes": 56, "padding_bytes": 60, "packet_size": 64, "packets_per_frame": 68,
    "timestamp": 72, "frames_behind": 80, "camera": 88, "id": 96, "allocated_image_bytes": 104,
    "little_endian": 112, "data_in_padding": 116,
}


def test_video_frame_layout_matches_the_header():
    assert {name: getattr(dc1394.VideoFrame, name).offset for name in FRAME_OFFSETS} \
        == FRAME_OFFSETS
    assert ctypes.sizeof(dc1394.VideoFrame) == 120


def test_camera_list_and_camera_layouts_match_the_header():
    # same C program: camera_list num 0, ids 8 (size 16); camera_id unit 0, guid 8 (size 16);
    # dc1394camera_t vendor 144, model 152 (size 200)
    assert (dc1394.CameraList.num.offset, dc1394.CameraList.ids.offset) == (0, 8)
    assert ctypes.sizeof(dc1394.CameraList) == 16
    assert (dc1394.CameraId.unit.offset, dc1394.CameraId.guid.offset) == (0, 8)
    assert ctypes.sizeof(dc1394.CameraId) == 16
    assert (dc1394.CameraStruct.vendor.offset, dc1394.CameraStruct.model.offset) == (144, 152)
    assert ctypes.sizeof(dc1394.CameraStruct) == 200


#: Our ctypes mirror of each C struct, checked field by field.
STRUCTS = {
    "dc1394video_frame_t": dc1394.VideoFrame,
    "dc1394camera_t": dc1394.CameraStruct,
    "dc1394camera_list_t": dc1394.CameraList,
    "dc1394camera_id_t": dc1394.CameraId,
    "dc1394video_modes_t": dc1394.VideoModes,
    "dc1394framerates_t": dc1394.FrameRates,
}


def _compile_against_the_installed_header(tmp_path: Path, body: str) -> str | None:
    """Compile and run a C program including <dc1394/dc1394.h>; None without a compiler or header.

    The compiler finds the header wherever libdc1394-dev put it (its own search
    path, plus pkg-config's flags when pkg-config knows the package).
    """
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        return None
    flags: list[str] = []
    if shutil.which("pkg-config"):
        found = subprocess.run(["pkg-config", "--cflags", "libdc1394-2"], capture_output=True,
                               text=True)
        if found.returncode == 0:
            flags = found.stdout.split()
    source = tmp_path / "layout.c"
    source.write_text("#include <stdio.h>\n#include <stddef.h>\n#include <dc1394/dc1394.h>\n"
                      f"int main(void){{{body} return 0;}}\n")
    binary = tmp_path / "layout"
    built = subprocess.run([compiler, *flags, str(source), "-o", str(binary)],
                           capture_output=True, text=True)
    if built.returncode != 0:
        if "dc1394/dc1394.h" in built.stderr:
            return None                 # no libdc1394-dev on this machine
        raise AssertionError(f"the layout program does not compile:\n{built.stderr}")
    return subprocess.run([str(binary)], check=True, capture_output=True, text=True).stdout


def test_every_struct_layout_matches_the_installed_header(tmp_path):
    """Regression guard: a libdc1394 upgrade that moves a field fails here, not on the robot."""
    body = ""
    for c_name, mirror in STRUCTS.items():
        for field, *_ in mirror._fields_:
            body += f'printf("{c_name} {field} %zu\\n", offsetof({c_name}, {field}));'
        body += f'printf("{c_name} sizeof %zu\\n", sizeof({c_name}));'
    out = _compile_against_the_installed_header(tmp_path, body)
    if out is None:
        pytest.skip("needs a C compiler and libdc1394-dev's headers (.ci/run installs them)")
    measured: dict[str, dict[str, int]] = {}
    for line in out.splitlines():
        c_name, field, value = line.split()
        measured.setdefault(c_name, {})[field] = int(value)
    for c_name, mirror in STRUCTS.items():
        ours = {field: getattr(mirror, field).offset for field, *_ in mirror._fields_}
        ours["sizeof"] = ctypes.sizeof(mirror)
        assert ours == measured[c_name], c_name


def test_missing_library_is_one_clear_line():
    camera = FireFly2Camera(library_names=("libdc1394-not-here.so.99",))
    with pytest.raises(HardwareError) as info:
        camera.open()
    message = str(info.value)
    assert message.startswith("libdc1394 is not installed")
    assert "libdc1394-25" in message
    assert "\n" not in message


def test_a_library_without_the_functions_is_refused():
    with pytest.raises(HardwareError, match="lacks a libdc1394 v2 function"):
        dc1394.load_library(("libm.so.6",))


@needs_library
def test_enumeration_returns_guid_unit_pairs():
    cameras = dc1394.enumerate_cameras()
    assert isinstance(cameras, list)
    assert all(isinstance(g, int) and isinstance(u, int) for g, u in cameras)


@needs_library
def test_no_camera_on_the_bus_is_one_clear_line():
    if dc1394.enumerate_cameras():
        pytest.skip("an IEEE 1394 camera is attached; this test is for a bus without one")
    camera = FireFly2Camera()
    with pytest.raises(HardwareError) as info:
        camera.open()
    message = str(info.value)
    assert "libdc1394 found no IEEE 1394 camera" in message
    assert message.startswith("camera firefly2:")
    assert "\n" not in message
    camera.close()  # after a failed open: must not raise


@pytest.mark.skipif(not LIBRARY_PRESENT or not dc1394.enumerate_cameras(),
                    reason="needs a FireFly2 (any IIDC camera) on the IEEE 1394 bus")
def test_capture_from_a_real_camera():
    with FireFly2Camera() as camera:
        frames = [camera.grab(1.0) for _ in range(5)]
    assert all(f is not None for f in frames)
    assert frames[0].pixels.shape == (240, 320, 2)
    assert frames[0].encoding == "uyvy"
    stamps = [f.camera_utime for f in frames]
    assert stamps == sorted(stamps)


def test_open_camera_builds_a_firefly2_with_the_configured_mode():
    camera = open_camera("firefly2:00b09d0100a1b2c3",
                         DriverConfig(video_mode="640x480_rgb8", frame_rate_hz=15.0))
    assert isinstance(camera, FireFly2Camera)
    assert camera.guid == 0x00B09D0100A1B2C3
    assert (camera.mode_id, camera.width, camera.height, camera.encoding) == (68, 640, 480, "rgb8")
    assert camera.frame_rate_hz == 15.0


def test_open_camera_refuses_a_bad_guid():
    with pytest.raises(HardwareError, match="hex GUID"):
        open_camera("firefly2:not-hex", DriverConfig())


def _fake_frame(pixels: bytes, *, width: int, height: int, stride: int, byte_order: int):
    buffer = (ctypes.c_ubyte * len(pixels)).from_buffer_copy(pixels)
    frame = dc1394.VideoFrame()
    frame.image = ctypes.cast(buffer, ctypes.POINTER(ctypes.c_ubyte))
    frame.size[0], frame.size[1] = width, height
    frame.stride = stride
    frame.yuv_byte_order = byte_order
    frame.timestamp = 1_700_000_000_123_456
    frame.frames_behind = 2
    frame.id = 5
    return frame, buffer


def test_frames_are_copied_without_row_padding():
    # 2x2 uyvy (4 bytes a row) in rows padded to a stride of 6 bytes
    raw = bytes([1, 2, 3, 4, 99, 99,
                 5, 6, 7, 8, 99, 99])
    frame, _keep = _fake_frame(raw, width=2, height=2, stride=6,
                               byte_order=dc1394.DC1394_BYTE_ORDER_UYVY)
    wall_to_monotonic_us = time.monotonic_ns() // 1000 - time.time_ns() // 1000
    copied = FireFly2Camera()._copy(frame)
    assert copied.pixels.tolist() == [[[1, 2], [3, 4]], [[5, 6], [7, 8]]]
    assert (copied.frame_id, copied.frames_behind) == (5, 2)
    # the 1394 stack's wall-clock stamp, moved onto the monotonic clock
    assert abs(copied.camera_utime - (1_700_000_000_123_456 + wall_to_monotonic_us)) < 100_000
    assert copied.encoding == "uyvy"


def test_yuyv_frames_are_reordered_to_uyvy():
    # Y0 U Y1 V = 10 20 30 40 becomes U Y0 V Y1 = 20 10 40 30
    frame, _keep = _fake_frame(bytes([10, 20, 30, 40]), width=2, height=1, stride=4,
                               byte_order=dc1394.DC1394_BYTE_ORDER_YUYV)
    copied = FireFly2Camera()._copy(frame)
    assert copied.pixels.reshape(-1).tolist() == [20, 10, 40, 30]


def test_a_frame_smaller_than_the_mode_is_refused():
    frame, _keep = _fake_frame(bytes(4), width=2, height=1, stride=2,
                               byte_order=dc1394.DC1394_BYTE_ORDER_UYVY)
    with pytest.raises(HardwareError, match="does not fit mode"):
        FireFly2Camera()._copy(frame)


@pytest.mark.parametrize("kwargs", [dict(video_mode="1024x768_mono8"), dict(frame_rate_hz=25.0),
                                    dict(iso_speed_mbps=300)],
                         ids=["mode", "rate", "iso-speed"])
def test_bad_firefly2_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        FireFly2Camera(**kwargs)


def test_uyvy_frames_decode_through_the_learners_conversion():
    """What the FireFly2 sends is what lexlcm.bus.conversions.image_from_msg turns into RGB."""
    from hardware_driver.camera import Frame, frame_to_msg
    from lexlcm.bus.conversions import image_from_msg

    # U=128, V=128 (no colour) with Y0 = Y1 = 200: a light grey pixel pair
    pixels = np.array([[[128, 200], [128, 200]]], np.uint8)
    msg = frame_to_msg(Frame(pixels, "uyvy", camera_utime=7, frame_id=0), frame_seq=3)
    assert (msg.encoding, msg.width, msg.height, msg.stride, msg.size) == ("uyvy", 2, 1, 4, 4)
    rgb = image_from_msg(msg)
    assert rgb.shape == (1, 2, 3)
    # BT.601: R = G = B = 1.164 (Y - 16) = 214 for Y = 200 and neutral chroma
    assert np.all(np.abs(rgb.astype(int) - 214) <= 2)
