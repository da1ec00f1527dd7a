"""``lexlcm driver probe`` and ``lexlcm driver calibrate``: bring-up of the robot's devices.

Probe looks at each device on its own and says what it found, one part after
another, so that one missing device does not hide the state of the others:
the IEEE 1394 cameras (GUID, vendor, model, the video modes the driver knows
that each supports), one frame from the configured camera written to a PNG,
and the kicker's firmware (its ``P`` answer: protocol, watchdog period,
motion cap, e-stop latch; and its ``H`` status). Calibrate runs
:func:`hardware_driver.calibration.calibrate` and writes the file that
``driver.calibration_file`` names.
"""

from __future__ import annotations

import ctypes
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hardware_driver.config import VIDEO_MODES, DriverConfig
from lexlcm.errors import HardwareError

__all__ = ["describe_cameras", "grab_one", "probe_kicker", "probe", "parse_board"]


def describe_cameras(lib: Any) -> list[dict[str, Any]]:
    """Every IIDC camera on the bus: ``guid``, ``vendor``, ``model``, ``modes`` (driver mode names).

    Args:
        lib: a loaded libdc1394 (:func:`hardware_driver.dc1394.load_library`).
    """
    from hardware_driver import dc1394

    context = lib.dc1394_new()
    if not context:
        raise HardwareError("libdc1394: dc1394_new failed (no IEEE 1394 stack on this machine?)")
    cameras = []
    try:
        for guid, _unit in dc1394.enumerate_guids(lib, context):
            camera = lib.dc1394_camera_new(context, guid)
            if not camera:
                cameras.append({"guid": guid, "vendor": "?", "model": "?", "modes": []})
                continue
            try:
                info = camera.contents
                modes = dc1394.VideoModes()
                err = lib.dc1394_video_get_supported_modes(camera, ctypes.byref(modes))
                ids = [int(modes.modes[i]) for i in range(min(modes.num, len(modes.modes)))] \
                    if err == dc1394.DC1394_SUCCESS else []
                cameras.append({
                    "guid": guid,
                    "vendor": (info.vendor or b"?").decode("ascii", "replace"),
                    "model": (info.model or b"?").decode("ascii", "replace"),
                    "modes": [name for name, spec in VIDEO_MODES.items() if spec[0] in ids]})
            finally:
                lib.dc1394_camera_free(camera)
    finally:
        lib.dc1394_free(context)
    return cameras


def grab_one(camera: Any, timeout_s: float, *, clock: Callable[[], float] = time.monotonic
             ) -> np.ndarray:
    """One frame of an opened-and-started camera as ``(H, W, 3)`` RGB.

    Raises:
        HardwareError: no frame within ``timeout_s``.
    """
    from hardware_driver.camera import frame_to_msg
    from lexlcm.bus.conversions import image_from_msg

    deadline = clock() + timeout_s
    while clock() < deadline:
        frame = camera.grab(min(0.1, timeout_s))
        if frame is not None:
            return image_from_msg(frame_to_msg(frame, frame_seq=0))
    raise HardwareError(f"camera {camera.source}: no frame within {timeout_s:g} s")


def probe_kicker(link: Any) -> list[str]:
    """Lines describing the kicker firmware behind an unopened :class:`KickerLink`."""
    with link:
        status = link.status()
        return [f"kicker on {link.port}: firmware {link.firmware}, watchdog period "
                f"{link.watchdog_s * 1000:g} ms, motion cap {link.motion_cap_s:g} s, "
                f"e-stop {'LATCHED' if link.estopped else 'clear'}",
                f"kicker status: {status.state}, last motion seq {status.motion_seq} "
                f"({status.outcome})"]


def probe(config: DriverConfig, *, png_path: str, kicker_port: str,
          say: Callable[[str], Any] = print, library_names: Any = None) -> int:
    """Probe the cameras, the configured camera and the kicker; 0 if every part answered, else 1."""
    import cv2

    from hardware_driver import dc1394
    from hardware_driver.camera_sources import open_camera
    from hardware_driver.kicker import KickerLink

    failures = 0
    try:
        lib = dc1394.load_library(library_names or dc1394.LIBRARY_NAMES)
        cameras = describe_cameras(lib)
        say(f"IEEE 1394 cameras: {len(cameras)}")
        for c in cameras:
            say(f"  GUID {c['guid']:016x}: {c['vendor']} {c['model']}; modes "
                f"{', '.join(c['modes']) or 'none the driver knows'}")
    except HardwareError as e:
        say(f"IEEE 1394 cameras: {e}")
        if config.camera.startswith("firefly2"):
            failures += 1
    try:
        camera = open_camera(config.camera, config)
        with camera:
            rgb = grab_one(camera, config.grab_timeout_s)
        cv2.imwrite(png_path, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        say(f"camera {config.camera}: one {rgb.shape[1]}x{rgb.shape[0]} frame written to "
            f"{png_path}")
    except HardwareError as e:
        say(f"camera {config.camera}: {e}")
        failures += 1
    try:
        for line in probe_kicker(KickerLink(kicker_port, baud=config.kicker_baud,
                                            ack_timeout_s=config.kicker_ack_timeout_s,
                                            retries=config.kicker_retries)):
            say(line)
    except HardwareError as e:
        say(f"kicker on {kicker_port}: {e}")
        failures += 1
    return 1 if failures else 0


def parse_board(text: str) -> tuple[int, int]:
    """``"7x5"`` -> ``(7, 5)``: inner corners per row and per column.

    Raises:
        HardwareError: not two integers >= 2 joined by ``x``.
    """
    parts = text.lower().split("x")
    try:
        columns, rows = (int(p) for p in parts)
    except ValueError as e:
        raise HardwareError(f"--board: expected COLUMNSxROWS of inner corners such as 7x5, "
                            f"got {text!r}") from e
    if columns < 2 or rows < 2:
        raise HardwareError(f"--board: a board needs at least 2x2 inner corners, got {text!r}")
    return columns, rows
