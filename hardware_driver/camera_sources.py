"""The camera for a source string (the ``driver.camera`` value or ``--camera``).

``firefly2`` / ``firefly2:GUID``
    The robot's Point Grey FireFly2 on IEEE 1394, through libdc1394 v2
    (:mod:`hardware_driver.camera_firefly2`); frames are ``uyvy`` (the paper's
    320x240 YUV422 mode) and stamped by the IEEE 1394 stack.
``images:GLOB``
    A recorded sequence (:mod:`hardware_driver.camera_images`); ``rgb8``.
``v4l2:N``
    ``/dev/videoN`` through opencv (:mod:`hardware_driver.camera_v4l2`); ``rgb8``.
"""

from __future__ import annotations

from typing import Any

from hardware_driver.camera import Camera
from hardware_driver.camera_firefly2 import FireFly2Camera
from hardware_driver.camera_images import ImageSequenceCamera
from hardware_driver.camera_v4l2 import V4L2Camera
from hardware_driver.config import FEATURE_KEYS
from lexlcm.errors import HardwareError

__all__ = ["open_camera"]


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
                              dma_buffers=config.dma_buffers,
                              reset_on_open=config.reset_on_open,
                              max_consecutive_errors=config.max_consecutive_errors,
                              feature_mode=config.camera_feature_mode,
                              features={name: getattr(config, key)
                                        for key, name in FEATURE_KEYS.items()},
                              bayer_pattern=config.bayer_pattern)
    raise HardwareError(f"unknown camera source {source!r} (known: firefly2, firefly2:GUID, "
                        f"images:GLOB, v4l2:N)")
