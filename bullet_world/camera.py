"""The robot's camera: pose from the robot's pose, rendering, and projection of world points.

The camera is fixed on the robot (Fig. 7b): ``camera_offset_m`` ahead of the
robot's centre, ``camera_height_m`` above the floor, looking straight ahead and
``camera_pitch_deg`` down. PyBullet's matrices are column-major 4 x 4 lists;
:func:`project` applies them in numpy, the same way the renderer does, so that
the ground truth (object axis in the image, object in the frustum) matches
what the frames show.

The floor is not a body the renderer draws: it is flat, of one colour and lit by a
directional light without specular, so every pixel of it has the one colour
:func:`floor_color` (the renderer's own, measured once), and the renderer, which
rasterises a triangle over its whole bounding box on the screen, spent three
quarters of a frame on the floor's two triangles that fill the frame.
:func:`compose_floor` paints that colour into the pixels the renderer left empty
(depth 1) whose view ray meets the floor's square before the far plane. A frame
so composed is the frame with the floor drawn but for the odd pixel where an
object touches the floor and the drawn floor, at the same depth, would have
covered it (``tests/world/test_world_floor.py``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

from bullet_world.bodies import floor_quad
from bullet_world.config import WorldConfig

__all__ = ["CameraView", "camera_view", "project", "in_frame", "render", "axis_angle_deg",
           "compose_floor", "floor_color", "floor_pixels", "RENDERING"]

#: How frames are made; part of the test images' cache key (a change draws them again).
RENDERING = "tiny renderer, shadows off, floor composed (camera.compose_floor)"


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
    return draw(view.width, view.height, view.view_matrix, view.projection_matrix, config,
                client=client)


def draw(width: int, height: int, view_matrix, projection_matrix, config: WorldConfig, *,
         client: int) -> np.ndarray:
    """The bodies of ``client`` drawn by the tiny renderer on a ``width`` x ``height``
    image through these matrices, and the floor composed into it (:func:`compose_floor`)."""
    _, _, rgba, depth, _ = p.getCameraImage(
        width, height, list(view_matrix), list(projection_matrix),
        lightDirection=config.light_direction, lightAmbientCoeff=config.light_ambient,
        lightDiffuseCoeff=config.light_diffuse, lightSpecularCoeff=0.0, shadow=0,
        renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=client)
    rgb = np.array(np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3])
    compose_floor(rgb, np.asarray(depth).reshape(height, width), view_matrix,
                  projection_matrix, config)
    return rgb


def compose_floor(rgb: np.ndarray, depth: np.ndarray, view_matrix, projection_matrix,
                  config: WorldConfig) -> None:
    """Paint the floor into ``rgb`` (in place): :func:`floor_color` where nothing was drawn
    (``depth`` 1) and the pixel's ray meets the floor (:func:`floor_pixels`)."""
    empty = depth >= 1.0
    meets = floor_pixels(rgb.shape[1], rgb.shape[0], view_matrix, projection_matrix,
                         config.floor_size_m / 2)
    rgb[empty if meets is None else empty & meets] = floor_color(config)


def floor_pixels(width: int, height: int, view_matrix, projection_matrix,
                 half_size: float) -> np.ndarray | None:
    """Which pixels' view rays meet the floor (the square ``|x|, |y| <= half_size`` of
    the plane z = 0) between the near and the far plane: a ``(height, width)`` mask, or
    None when every pixel's does.

    The pixels that do are the image of a convex region of the floor (the square cut by
    the frustum), so when the rays of the four corner pixels meet it every ray does;
    otherwise each pixel's ray is followed.
    """
    inverse = np.linalg.inv(np.asarray(projection_matrix, dtype=np.float64).reshape(4, 4).T
                            @ np.asarray(view_matrix, dtype=np.float64).reshape(4, 4).T)

    def meet(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        # pixel centres in normalised device coordinates, on the near and the far plane
        x, y = 2.0 * (u + 0.5) / width - 1.0, 1.0 - 2.0 * (v + 0.5) / height
        ends = []
        for z in (-1.0, 1.0):
            point = inverse @ np.stack([x, y, np.full_like(x, z), np.ones_like(x)])
            ends.append(point[:3] / point[3])
        near, far = ends
        dz = far[2] - near[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(dz != 0.0, -near[2] / dz, -1.0)
        hit = near[:2] + t * (far[:2] - near[:2])
        return (t >= 0.0) & (t <= 1.0) & (np.abs(hit) <= half_size).all(axis=0)

    corners = meet(np.array([0.0, width - 1.0, 0.0, width - 1.0]),
                   np.array([0.0, 0.0, height - 1.0, height - 1.0]))
    if corners.all():
        return None
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    return meet(u.ravel(), v.ravel()).reshape(height, width)


def floor_color(config: WorldConfig) -> np.ndarray:
    """The floor's colour in a frame, ``uint8`` RGB: a patch of floor drawn by the tiny
    renderer with the world's light, seen from above (diffuse and ambient light do not
    depend on where they are seen from, and there is no specular)."""
    return np.array(_floor_color(tuple(config.carpet_color), tuple(config.light_direction),
                                 config.light_ambient, config.light_diffuse), dtype=np.uint8)


@functools.lru_cache(maxsize=16)
def _floor_color(color: tuple, light: tuple, ambient: float, diffuse: float
                 ) -> tuple[int, int, int]:
    client = p.connect(p.DIRECT)
    try:
        p.createMultiBody(0, -1, floor_quad(1.0, [*color, 1.0], client=client), [0, 0, 0],
                          physicsClientId=client)
        view = p.computeViewMatrix([0, 0, 1], [0, 0, 0], [0, 1, 0], physicsClientId=client)
        proj = p.computeProjectionMatrixFOV(20.0, 1.0, 0.1, 10.0, physicsClientId=client)
        _, _, rgba, _, _ = p.getCameraImage(
            4, 4, view, proj, lightDirection=list(light), lightAmbientCoeff=ambient,
            lightDiffuseCoeff=diffuse, lightSpecularCoeff=0.0, shadow=0,
            renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=client)
        r, g, b = np.asarray(rgba, dtype=np.uint8).reshape(4, 4, 4)[2, 2, :3].tolist()
        return r, g, b
    finally:
        p.disconnect(physicsClientId=client)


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
