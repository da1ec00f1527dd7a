"""Helpers of the hardware-driver tests: scripted scenes and the camera that draws them.

The scene camera draws a red disc on green carpet wherever the test's scene
function puts it, as a function of what the emulated firmware has *executed*
so far, so that a kick really moves (or loses) the object in the next frames.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import cv2
import numpy as np

from hardware_driver.camera import Camera, Frame
from hardware_driver.emulator import Firmware

CARPET_RGB = (40, 140, 50)
OBJECT_RGB = (200, 30, 30)
#: Odd sizes put the principal point ((W-1)/2, (H-1)/2) on the pixel (80, 60).
SCENE_W, SCENE_H = 161, 121


def scene_image(centre: tuple[int, int] | None, *, width: int = SCENE_W, height: int = SCENE_H,
                radius: int = 10) -> np.ndarray:
    """RGB carpet with a disc at ``centre`` (None: empty carpet). A disc's centroid is its centre."""
    rgb = np.empty((height, width, 3), np.uint8)
    rgb[:] = CARPET_RGB
    if centre is not None:
        cv2.circle(rgb, centre, radius, OBJECT_RGB, -1)
    return rgb


class SceneCamera(Camera):
    """Frames drawn from ``scene(executed_commands)``, paced at ``frame_rate_hz`` of wall time.

    Args:
        scene: maps the list of commands the firmware executed to a disc centre (or None).
        firmware: whose ``executed`` list drives the scene.
        on_frame: called with the frame count after each frame (tests hook stops in here).
    """

    encoding = "rgb8"

    def __init__(self, scene: Callable[[list], tuple[int, int] | None], firmware: Firmware, *,
                 frame_rate_hz: float = 500.0, on_frame: Callable[[int], None] | None = None):
        self.scene = scene
        self.firmware = firmware
        self.frame_rate_hz = frame_rate_hz
        self.on_frame = on_frame
        self.source = "scene"
        self.count = 0
        self.opened = self.started = False

    def open(self) -> None:
        self.opened = True

    def start(self) -> None:
        self.started = True

    def grab(self, timeout_s: float) -> Frame:
        time.sleep(1.0 / self.frame_rate_hz)
        rgb = scene_image(self.scene(list(self.firmware.executed)))
        frame = Frame(rgb, "rgb8", camera_utime=round(self.count * 1e6 / self.frame_rate_hz),
                      frame_id=self.count)
        self.count += 1
        if self.on_frame is not None:
            self.on_frame(self.count)
        return frame

    def stop(self) -> None:
        self.started = False

    def close(self) -> None:
        self.stop()
        self.opened = False


#: Driver parameters of the scene tests: a camera looking straight down from 1 m,
#: f = 100 px, so 1 px = 1 cm on the floor, and the image centre (80, 60) on the
#: floor point 0.31 m ahead, i.e. at the working distance (the circling pivot).
SCENE_CONFIG = dict(camera_height_m=1.0, camera_pitch_deg=90.0, camera_offset_m=0.31,
                    fx_px=100.0, fy_px=100.0, object_height_m=0.0, working_distance_m=0.31,
                    lost_frames=3, settle_frames=3, settle_px=0.5, settle_max_s=2.0,
                    start_wait_s=0.2, kicker_ack_timeout_s=0.2, kicker_motion_timeout_s=5.0)
