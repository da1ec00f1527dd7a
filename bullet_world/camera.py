"""The robot's camera: pose from the robot's pose, rendering, and projection of world points.

The camera is fixed on the robot (Fig. 7b): ``camera_offset_m`` ahead of the
robot's centre, ``camera_height_m`` above the floor, looking straight ahead and
``camera_pitch_deg`` down. PyBullet's matrices are column-major 4 x 4 lists;
:func:`project` applies them in numpy, the same way the renderer does, so that
the ground truth (object axis in the image, object in the frustum) matches
what the frames show.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

from bullet_world.config import WorldConfig

__all__ = ["CameraView", "camera_view", "project", "in_frame", "render", "axis_angle_deg"]


@dataclass(frozen=True)
class CameraView:
    """Where the camera is and how it projects.

    Attributes:
        eye: camera position, world frame, metres.
        target: a point the optical axis passes through.
        up: the camera's up vector.
        view_matrix: PyBullet view matrix (16 floats, column-major).
        projection_matrix: PyBullet projection matrix (16 floats, column-major).
        width, height: frame size in pixels.
    """

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float]
    view_matrix: tuple[float, ...]
    projection_matrix: tuple[float, ...]
    width: int
    height: int


def camera_view(config: WorldConfig, robot_x: float, robot_y: float, robot_yaw: float,
                *, client: int) -> CameraView:
    """The camera of a robot at ``(robot_x, robot_y)`` facing ``robot_yaw`` (radians).

    Args:
        config: world parameters (camera_* keys, image size).
        robot_x, robot_y: robot centre on the floor, metres.
        robot_yaw: heading, radians, counter-clockwise from the world x axis.
        client: PyBullet physics client id.
    """
    forward = np.array([math.cos(robot_yaw), math.sin(robot_yaw), 0.0])
    pitch = math.radians(config.camera_pitch_deg)
    eye = np.array([robot_x, robot_y, 0.0]) + config.camera_offset_m * forward
    eye[2] = config.camera_height_m
    look = math.cos(pitch) * forward + np.array([0.0, 0.0, -math.sin(pitch)])
    up = math.sin(pitch) * forward + np.array([0.0, 0.0, math.cos(pitch)])
    target = eye + look
    view = p.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist(), physicsClientId=client)
    proj = p.computeProjectionMatrixFOV(config.camera_fov_deg,
                                        config.image_width / config.image_height,
                                        config.camera_near_m, config.camera_far_m,
                                        physicsClientId=client)
    return CameraView(eye=tuple(eye.tolist()), target=tuple(target.tolist()),
                      up=tuple(up.tolist()), view_matrix=tuple(view),
                      projection_matrix=tuple(proj), width=config.image_width,
                      height=config.image_height)


def render(view: CameraView, config: WorldConfig, *, client: int) -> np.ndarray:
    """Render the camera's frame with the tiny (CPU) renderer, shadows off.

    Returns:
        ``uint8`` RGB array of shape ``(height, width, 3)``.
    """
    _, _, rgba, _, _ = p.getCameraImage(
        view.width, view.height, list(view.view_matrix), list(view.projection_matrix),
        lightDirection=config.light_direction, lightAmbientCoeff=config.light_ambient,
        lightDiffuseCoeff=config.light_diffuse, lightSpecularCoeff=0.0, shadow=0,
        renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=client)
    rgba = np.asarray(rgba, dtype=np.uint8).reshape(view.height, view.width, 4)
    return np.ascontiguousarray(rgba[:, :, :3])


def project(view: CameraView, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates of world points, as the renderer draws them.

    Args:
        view: the camera.
        points: ``(N, 3)`` world points.

    Returns:
        ``(pixels, in_front)``: ``(N, 2)`` pixel coordinates ``(x right, y down)``
        and ``(N,)`` booleans, True where the point is in front of the camera.
    """
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    v = np.asarray(view.view_matrix, dtype=np.float64).reshape(4, 4).T
    pm = np.asarray(view.projection_matrix, dtype=np.float64).reshape(4, 4).T
    homogeneous = np.hstack([points, np.ones((len(points), 1))])
    clip = homogeneous @ (pm @ v).T
    w = clip[:, 3]
    in_front = w > 1e-9
    safe_w = np.where(in_front, w, 1.0)
    ndc = clip[:, :2] / safe_w[:, None]
    pixels = np.empty_like(ndc)
    pixels[:, 0] = (ndc[:, 0] + 1.0) * 0.5 * view.width
    pixels[:, 1] = (1.0 - ndc[:, 1]) * 0.5 * view.height
    return pixels, in_front


def in_frame(view: CameraView, point: np.ndarray) -> bool:
    """True when ``point`` (world) is in front of the camera and projects inside the frame."""
    pixels, in_front = project(view, np.asarray(point, dtype=np.float64)[None, :])
    x, y = pixels[0]
    return bool(in_front[0] and 0.0 <= x < view.width and 0.0 <= y < view.height)


def axis_angle_deg(view: CameraView, centre: np.ndarray, axis: np.ndarray,
                   half_length: float) -> float:
    """Image-space angle of a 3-D axis through ``centre`` (perception's convention).

    The segment ``centre +- half_length * axis`` is projected; the angle is in
    degrees, 0 = image-horizontal, positive = counter-clockwise on screen,
    folded into ``[-90, 90)``.
    """
    centre = np.asarray(centre, dtype=np.float64)
    axis = np.asarray(axis, dtype=np.float64)
    # a short segment: the tangent of the projected axis at the centre
    step = 0.25 * half_length
    (a, b), _ = project(view, np.stack([centre - step * axis, centre + step * axis]))
    theta = math.degrees(math.atan2(-(b[1] - a[1]), b[0] - a[0]))
    folded = (theta + 90.0) % 180.0 - 90.0
    return folded - 180.0 if folded >= 90.0 else folded
