"""Ground-plane geometry against numbers worked out by hand (hardware_driver/geometry.py)."""

from __future__ import annotations

import math

import pytest

from hardware_driver.geometry import (BaseMove, GroundPlaneCamera, approach_move, circle_move,
                                      displacement, to_new_frame)


def cam(**kw) -> GroundPlaneCamera:
    values = dict(height_m=1.0, pitch_deg=90.0, fx_px=100.0, fy_px=100.0, cx_px=80.0,
                  cy_px=60.0, offset_m=0.0)
    values.update(kw)
    return GroundPlaneCamera(**values)


@pytest.mark.parametrize("camera, pixel, expected", [
    # Principal point, pitch 45, h 1: the axis meets the floor after t = h / sin 45 = sqrt 2,
    # x = t cos 45 = 1.
    pytest.param(cam(pitch_deg=45.0), (80, 60), (1.0, 0.0), id="axis-45deg"),
    # Straight down from 1 m with f = 100: 20 px to the right is a = 0.2, t = 1, y = -0.2
    # (image right = robot right = -y); x is the camera's own offset.
    pytest.param(cam(offset_m=0.31), (100, 60), (0.31, -0.2), id="down-right-20px"),
    # 20 px up (v = 40): b = -0.2, x = offset + t (cos 90 - b sin 90) = 0.31 + 0.2.
    pytest.param(cam(offset_m=0.31), (80, 40), (0.51, 0.0), id="down-up-20px"),
    # Pitch 30, h 0.5, f 200, b = 0.5: the ray is 30 + atan(0.5) = 56.565 deg below the
    # horizontal, so x = h cot(56.565 deg) = 0.5 * 0.660254 = 0.330127.
    pytest.param(cam(height_m=0.5, pitch_deg=30.0, fx_px=200.0, fy_px=200.0, cx_px=100.0,
                     cy_px=100.0), (100, 200), (0.330127, 0.0), id="pitch30-below-axis"),
    # Same camera, a = 0.25 on the axis row: t = h / sin 30 = 1, x = cos 30 = 0.866025, y = -0.25.
    pytest.param(cam(height_m=0.5, pitch_deg=30.0, fx_px=200.0, fy_px=200.0, cx_px=100.0,
                     cy_px=100.0), (150, 100), (0.866025, -0.25), id="pitch30-right"),
    # A camera 0.1 m behind the robot centre shifts every x by -0.1: 1.0 - 0.1.
    pytest.param(cam(pitch_deg=45.0, offset_m=-0.1), (80, 60), (0.9, 0.0), id="offset-behind"),
])
def test_pixel_to_ground_matches_hand_numbers(camera, pixel, expected):
    x, y = camera.pixel_to_ground(*pixel)
    assert x == pytest.approx(expected[0], abs=1e-6)
    assert y == pytest.approx(expected[1], abs=1e-6)


def test_plane_above_the_floor_shortens_the_ray():
    # Straight down from 1 m onto a plane 0.5 m high: t = 0.5, so a = 0.2 gives y = -0.1.
    x, y = cam().pixel_to_ground(100, 60, plane_height_m=0.5)
    assert (x, y) == pytest.approx((0.0, -0.1))


@pytest.mark.parametrize("v", [60 - 100 * math.tan(math.radians(30)), 0.0],
                         ids=["on-horizon", "above-horizon"])
def test_rays_at_or_above_the_horizon_meet_no_floor(v):
    # Pitch 30: the horizon is where b = -tan 30 = -0.577, i.e. v = 60 - 57.7 = 2.3 px.
    assert cam(pitch_deg=30.0).pixel_to_ground(80, v) is None


def test_from_fov_derives_focal_length_and_centre():
    # vfov 90 over 240 rows: fy = 120 / tan 45 = 120; square pixels; centre ((320-1)/2, (240-1)/2).
    camera = GroundPlaneCamera.from_fov(width=320, height=240, vfov_deg=90.0, height_m=0.6,
                                        pitch_deg=53.0)
    assert (camera.fx_px, camera.fy_px) == pytest.approx((120.0, 120.0))
    assert (camera.cx_px, camera.cy_px) == (159.5, 119.5)


def test_from_fov_keeps_calibrated_values():
    camera = GroundPlaneCamera.from_fov(width=320, height=240, vfov_deg=90.0, height_m=0.6,
                                        pitch_deg=53.0, fx_px=400.0, fy_px=410.0, cx_px=150.0,
                                        cy_px=125.0)
    assert (camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px) == (400.0, 410.0, 150.0, 125.0)


@pytest.mark.parametrize("pixel", [(10, 230), (160, 120), (300, 200), (45.5, 100.25)],
                         ids=["bottom-left", "centre", "right", "fractional"])
def test_ground_to_pixel_inverts_pixel_to_ground(pixel):
    camera = GroundPlaneCamera.from_fov(width=320, height=240, vfov_deg=50.0, height_m=0.6,
                                        pitch_deg=53.0, offset_m=-0.1)
    point = camera.pixel_to_ground(*pixel, plane_height_m=0.05)
    assert camera.ground_to_pixel(*point, plane_height_m=0.05) == pytest.approx(pixel)


@pytest.mark.parametrize("kwargs", [dict(height_m=0.0), dict(pitch_deg=0.0),
                                    dict(pitch_deg=91.0), dict(fx_px=0.0)],
                         ids=["no-height", "level", "past-vertical", "no-focal-length"])
def test_bad_camera_values_are_refused(kwargs):
    with pytest.raises(ValueError):
        cam(**kwargs)


@pytest.mark.parametrize("radius, angle, expected", [
    # Anticlockwise 90 deg about the point 0.31 ahead: from (0, 0) the robot goes to
    # pivot + R(90)(-0.31, 0) = (0.31, -0.31), facing +y (yaw 90).
    pytest.param(0.31, 90.0, BaseMove(0.31, -0.31, 90.0), id="ccw-90"),
    # Clockwise 90 about 0.5 ahead: (0.5, 0.5), facing -y.
    pytest.param(0.5, -90.0, BaseMove(0.5, 0.5, -90.0), id="cw-90"),
    # Half a turn: to the far side, 2 r ahead, facing back.
    pytest.param(0.3, 180.0, BaseMove(0.6, 0.0, 180.0), id="half-turn"),
])
def test_circle_move(radius, angle, expected):
    assert tuple(circle_move(radius, angle)) == pytest.approx(tuple(expected), abs=1e-12)


def test_a_still_point_seen_after_circling():
    # Point 0.1 m beyond the pivot (0.41, 0). After circling 90 deg anticlockwise the robot
    # stands at (0.31, -0.31) facing +y: the point is 0.31 ahead and 0.1 to the right.
    assert to_new_frame((0.41, 0.0), circle_move(0.31, 90.0)) == pytest.approx((0.31, -0.1))


@pytest.mark.parametrize("angle", [40.0, -40.0, 135.0], ids=["ccw", "cw", "wide"])
def test_the_pivot_stays_put_while_circling(angle):
    assert to_new_frame((0.31, 0.0), circle_move(0.31, angle)) == pytest.approx((0.31, 0.0))


@pytest.mark.parametrize("target, distance, expected", [
    # Straight ahead at 1 m: drive 1 - 0.31 forward, no turn.
    pytest.param((1.0, 0.0), 0.31, BaseMove(0.69, 0.0, 0.0), id="ahead"),
    # To the left at 1 m: bearing 90, go to (0, 0.69) and turn 90.
    pytest.param((0.0, 1.0), 0.31, BaseMove(0.0, 0.69, 90.0), id="left"),
    # (0.3, -0.4): distance 0.5, unit bearing (0.6, -0.8), bearing -53.130 deg; the robot
    # goes to target - 0.3 * (0.6, -0.8) = (0.12, -0.16).
    pytest.param((0.3, -0.4), 0.3, BaseMove(0.12, -0.16, -53.130102), id="right-front"),
    # Too close (0.2 ahead, 0.31 wanted): back off 0.11.
    pytest.param((0.2, 0.0), 0.31, BaseMove(-0.11, 0.0, 0.0), id="back-off"),
])
def test_approach_move(target, distance, expected):
    move = approach_move(target, distance)
    assert tuple(move) == pytest.approx(tuple(expected), abs=1e-6)
    # after the move the target is straight ahead at the working distance
    assert to_new_frame(target, move) == pytest.approx((distance, 0.0), abs=1e-12)


def test_displacement_without_robot_motion():
    # a 3-4-5 triangle
    assert displacement((0.0, 0.0), (0.3, 0.4)) == pytest.approx(0.5)


def test_displacement_takes_out_the_robot_motion():
    move = circle_move(0.31, 90.0)
    # still object: seen at (0.31, -0.1) after the move (worked out above): no displacement
    assert displacement((0.41, 0.0), (0.31, -0.1), move) == pytest.approx(0.0, abs=1e-12)
    # the object rolled 0.2 further along the robot's new x axis meanwhile
    assert displacement((0.41, 0.0), (0.51, -0.1), move) == pytest.approx(0.2)
