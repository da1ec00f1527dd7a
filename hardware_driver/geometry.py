"""Floor geometry of the real robot: pixels to floor points, base motions, object displacement.

The real robot has no ground truth, so the reward of section 3.2.3 ("a reward
whose value is proportional to the moving distance of the object") is measured
by the camera: the object's image centroid before and after an action is
back-projected onto the floor plane with a calibrated pinhole camera, and the
distance between the two floor points, corrected for the robot's own motion,
is the displacement.

Frames (all right-handed, metres, degrees):

* **robot frame**: origin at the robot centre on the floor, ``x`` forward,
  ``y`` to the left, ``z`` up; yaw positive anticlockwise seen from above.
* **camera frame** (OpenCV's): ``x`` to the image right, ``y`` to the image
  bottom, ``z`` along the optical axis. The camera sits ``offset_m`` ahead of
  the robot centre, ``height_m`` above the floor, on the robot's centre line,
  pitched ``pitch_deg`` below the horizontal, with no roll.
* **pixels**: ``u`` to the right, ``v`` downward, pixel ``(i, j)`` centred at
  ``(i, j)`` (the convention of image moments, hence of
  :attr:`lexlcm.core.features.Percept.centroid`).

Pure Python (math only): no lcm, serial or camera imports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

__all__ = ["GroundPlaneCamera", "BaseMove", "circle_move", "approach_move", "to_new_frame",
           "displacement"]

Point = tuple[float, float]


@dataclass(frozen=True)
class GroundPlaneCamera:
    """A pinhole camera looking down at a flat floor.

    Attributes:
        height_m: optical centre above the floor (> 0).
        pitch_deg: optical axis below the horizontal, in (0, 90].
        fx_px, fy_px: focal lengths in pixels.
        cx_px, cy_px: principal point in pixels.
        offset_m: optical centre ahead of the robot centre (negative = behind).
    """

    height_m: float
    pitch_deg: float
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    offset_m: float = 0.0

    def __post_init__(self) -> None:
        if not self.height_m > 0:
            raise ValueError(f"height_m must be > 0, got {self.height_m}")
        if not 0 < self.pitch_deg <= 90:
            raise ValueError(f"pitch_deg must be in (0, 90], got {self.pitch_deg}")
        if not (self.fx_px > 0 and self.fy_px > 0):
            raise ValueError(f"focal lengths must be > 0, got {self.fx_px}, {self.fy_px}")

    @classmethod
    def from_fov(cls, *, width: int, height: int, vfov_deg: float, height_m: float,
                 pitch_deg: float, offset_m: float = 0.0, fx_px: float | None = None,
                 fy_px: float | None = None, cx_px: float | None = None,
                 cy_px: float | None = None) -> "GroundPlaneCamera":
        """A camera from its vertical field of view, any calibrated value taking precedence.

        ``fy = (height / 2) / tan(vfov / 2)``, ``fx = fy`` (square pixels), and the
        principal point at the image centre ``((width - 1) / 2, (height - 1) / 2)``.
        """
        if not 0 < vfov_deg < 180:
            raise ValueError(f"vfov_deg must be in (0, 180), got {vfov_deg}")
        fy = fy_px if fy_px is not None else (height / 2.0) / math.tan(math.radians(vfov_deg) / 2)
        fx = fx_px if fx_px is not None else fy
        return cls(height_m=height_m, pitch_deg=pitch_deg, fx_px=fx, fy_px=fy,
                   cx_px=(width - 1) / 2.0 if cx_px is None else cx_px,
                   cy_px=(height - 1) / 2.0 if cy_px is None else cy_px, offset_m=offset_m)

    def pixel_to_ground(self, u: float, v: float, plane_height_m: float = 0.0) -> Point | None:
        """The floor point (robot frame) seen at pixel ``(u, v)``; None at or above the horizon.

        With ``plane_height_m`` the ray is cut by the horizontal plane that high
        instead (an object's image centroid is its centre, above the floor),
        and the point returned is the one on the floor below the cut.

        The viewing ray in camera coordinates is ``(a, b, 1)`` with
        ``a = (u - cx) / fx``, ``b = (v - cy) / fy``. With the pitch ``p`` the
        camera axes in the robot frame are ``x_c = (0, -1, 0)``,
        ``y_c = (-sin p, 0, -cos p)``, ``z_c = (cos p, 0, -sin p)``, so the ray is
        ``(cos p - b sin p, -a, -(sin p + b cos p))``. It meets the plane
        ``h = height_m - plane_height_m`` below the optical centre after
        ``t = h / (sin p + b cos p)``.
        """
        drop = self.height_m - plane_height_m
        if drop <= 0:
            raise ValueError(f"plane_height_m {plane_height_m} is not below the camera "
                             f"({self.height_m} m)")
        a = (u - self.cx_px) / self.fx_px
        b = (v - self.cy_px) / self.fy_px
        p = math.radians(self.pitch_deg)
        down = math.sin(p) + b * math.cos(p)
        if down <= 1e-9:
            return None
        t = drop / down
        return (self.offset_m + t * (math.cos(p) - b * math.sin(p)), -t * a)

    def ground_to_pixel(self, x: float, y: float,
                        plane_height_m: float = 0.0) -> tuple[float, float] | None:
        """The pixel at which the point ``(x, y, plane_height_m)`` (robot frame) is seen; None behind the camera."""
        p = math.radians(self.pitch_deg)
        dx, dy, dz = x - self.offset_m, y, plane_height_m - self.height_m
        # camera coordinates: projections on x_c, y_c, z_c
        xc = -dy
        yc = -math.sin(p) * dx - math.cos(p) * dz
        zc = math.cos(p) * dx - math.sin(p) * dz
        if zc <= 1e-9:
            return None
        return (self.cx_px + self.fx_px * xc / zc, self.cy_px + self.fy_px * yc / zc)


class BaseMove(NamedTuple):
    """A planar motion of the robot, as the serial protocol's ``M`` command performs it.

    The robot translates by ``(x_m, y_m)`` in its frame at the start of the move,
    then turns by ``yaw_deg`` (anticlockwise seen from above). An omni-directional
    base (section 3.2.1) can do both at once; the end pose is the same.
    """

    x_m: float
    y_m: float
    yaw_deg: float


IDENTITY = BaseMove(0.0, 0.0, 0.0)


def circle_move(radius_m: float, angle_deg: float) -> BaseMove:
    """The base move of one step around the object (actions CIRCLE_CW / CIRCLE_CCW).

    The robot travels ``angle_deg`` (anticlockwise seen from above; CW is
    negative) on a circle of ``radius_m`` about the point ``(radius_m, 0)``
    ahead of it, turning so as to keep facing that point: it ends at
    ``(r - r cos a, -r sin a)`` with heading ``a``.
    """
    a = math.radians(angle_deg)
    return BaseMove(radius_m * (1.0 - math.cos(a)), -radius_m * math.sin(a), float(angle_deg))


def approach_move(target: Point, working_distance_m: float) -> BaseMove:
    """The base move that puts the floor point ``target`` straight ahead at ``working_distance_m``.

    With ``target`` at distance ``d`` and bearing ``b`` the robot goes to
    ``target - working_distance * (cos b, sin b)`` and turns by ``b``. A target
    nearer than the working distance makes the robot back off along the bearing.
    """
    tx, ty = target
    bearing = math.atan2(ty, tx)
    return BaseMove(tx - working_distance_m * math.cos(bearing),
                    ty - working_distance_m * math.sin(bearing), math.degrees(bearing))


def to_new_frame(point: Point, move: BaseMove) -> Point:
    """A floor point that did not move, in the robot frame after ``move``.

    ``p' = R(-yaw) (p - (x, y))``.
    """
    yaw = math.radians(move.yaw_deg)
    dx, dy = point[0] - move.x_m, point[1] - move.y_m
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * dx + s * dy, -s * dx + c * dy)


def displacement(before: Point, after: Point, move: BaseMove = IDENTITY) -> float:
    """How far the object moved on the floor during an action, metres.

    Args:
        before: object floor point in the robot frame before the action.
        after: object floor point in the robot frame after it.
        move: the robot's own motion during the action; a static object's
            ``before`` point is carried into the new frame with :func:`to_new_frame`
            first, so that circling a still object gives 0.
    """
    expected = to_new_frame(before, move)
    return math.hypot(after[0] - expected[0], after[1] - expected[1])
