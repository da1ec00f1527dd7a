"""Calibration from chessboard views rendered through a known pinhole camera (hardware_driver.calibration)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hardware_driver.calibration import calibrate, load_calibration
from lexlcm.errors import HardwareError

WIDTH, HEIGHT = 320, 240
K = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])
COLUMNS, ROWS, SQUARE_M = 7, 5, 0.03
PX_PER_M = 2000.0            # texture resolution
MARGIN_PX = 60


def board_texture() -> np.ndarray:
    """The printed board: (COLUMNS+1) x (ROWS+1) squares on a white margin."""
    square = int(SQUARE_M * PX_PER_M)
    h, w = (ROWS + 1) * square + 2 * MARGIN_PX, (COLUMNS + 1) * square + 2 * MARGIN_PX
    image = np.full((h, w), 255, np.uint8)
    for r in range(ROWS + 1):
        for c in range(COLUMNS + 1):
            if (r + c) % 2 == 0:
                y, x = MARGIN_PX + r * square, MARGIN_PX + c * square
                image[y:y + square, x:x + square] = 0
    return image


def render(rvec, tvec) -> np.ndarray:
    """The board seen by K from pose (rvec, tvec), board origin at its first inner corner."""
    rotation, _ = cv2.Rodrigues(np.asarray(rvec, np.float64))
    board_to_image = K @ np.column_stack([rotation[:, 0], rotation[:, 1], tvec])
    offset = MARGIN_PX + SQUARE_M * PX_PER_M
    texture_to_board = np.linalg.inv(np.array([[PX_PER_M, 0, offset], [0, PX_PER_M, offset],
                                               [0, 0, 1.0]]))
    return cv2.warpPerspective(board_texture(), board_to_image @ texture_to_board,
                               (WIDTH, HEIGHT), flags=cv2.INTER_AREA, borderValue=200)


def project(rvec, tvec, x: float, y: float) -> tuple[float, float]:
    points, _ = cv2.projectPoints(np.array([[x, y, 0.0]]), np.asarray(rvec, np.float64),
                                  np.asarray(tvec, np.float64), K, None)
    return float(points[0, 0, 0]), float(points[0, 0, 1])


VIEWS = [((0.0, 0.0, 0.0), (-0.09, -0.06, 0.45)),
         ((0.35, 0.0, 0.0), (-0.09, -0.05, 0.45)),
         ((-0.3, 0.2, 0.0), (-0.08, -0.06, 0.5)),
         ((0.0, 0.4, 0.1), (-0.1, -0.06, 0.45)),
         ((0.2, -0.35, -0.1), (-0.08, -0.07, 0.48)),
         ((-0.45, -0.3, 0.2), (-0.06, -0.08, 0.5)),
         ((0.5, 0.45, -0.2), (-0.12, -0.04, 0.5)),
         ((0.1, -0.5, 0.3), (-0.04, -0.07, 0.45))]
FLOOR_VIEW = ((0.6, 0.05, 0.02), (-0.1, -0.04, 0.42))


@pytest.fixture
def views(tmp_path):
    for i, (rvec, tvec) in enumerate(VIEWS):
        cv2.imwrite(str(tmp_path / f"view{i}.png"), render(rvec, tvec))
    cv2.imwrite(str(tmp_path / "floor.png"), render(*FLOOR_VIEW))
    return tmp_path


def test_intrinsics_and_the_floor_homography_are_recovered(views, tmp_path):
    calibration = calibrate(str(views / "view*.png"), str(views / "floor.png"), columns=COLUMNS,
                            rows=ROWS, square_m=SQUARE_M, floor_origin_m=(0.25, -0.1))
    matrix = calibration.camera_matrix
    assert matrix[0, 0] == pytest.approx(300.0, rel=0.02)
    assert matrix[1, 1] == pytest.approx(300.0, rel=0.02)
    assert (matrix[0, 2], matrix[1, 2]) == (pytest.approx(160.0, abs=4), pytest.approx(120.0, abs=4))
    assert calibration.rms_px < 0.5
    # a point 5 cm along the board's rows and 4 cm across from its first corner, which lies
    # at (0.25, -0.1) on the floor with the rows along the robot's x axis
    u, v = project(*FLOOR_VIEW, 0.05, 0.04)
    x, y = calibration.pixel_to_floor(u, v)
    assert (x, y) == (pytest.approx(0.30, abs=0.003), pytest.approx(-0.06, abs=0.003))

    path = tmp_path / "calibration.yaml"
    calibration.save(path)
    again = load_calibration(path)
    assert again.pixel_to_floor(u, v) == pytest.approx((x, y), abs=1e-9)


def test_a_rotated_board_gives_a_rotated_floor(views):
    calibration = calibrate(str(views / "view*.png"), str(views / "floor.png"), columns=COLUMNS,
                            rows=ROWS, square_m=SQUARE_M, floor_origin_m=(0.3, 0.0),
                            floor_yaw_deg=90.0)
    u, v = project(*FLOOR_VIEW, 0.06, 0.0)        # 6 cm along the rows, now the robot's +y
    assert calibration.pixel_to_floor(u, v) == (pytest.approx(0.3, abs=0.003),
                                                pytest.approx(0.06, abs=0.003))


def test_too_few_boards_is_one_clear_line(tmp_path):
    cv2.imwrite(str(tmp_path / "blank.png"), np.full((HEIGHT, WIDTH), 128, np.uint8))
    with pytest.raises(HardwareError, match=r"a 7x5 board was found in 0 of the 1 images"):
        calibrate(str(tmp_path / "*.png"), str(tmp_path / "blank.png"), columns=COLUMNS,
                  rows=ROWS, square_m=SQUARE_M, floor_origin_m=(0.0, 0.0))


def test_a_malformed_calibration_file_names_the_key(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("width: 320\nheight: 240\ncamera_matrix: [1, 2]\n")
    with pytest.raises(HardwareError, match="camera_matrix: expected numbers of shape"):
        load_calibration(path)


def test_driver_calibrate_writes_the_file_the_driver_loads(views, tmp_path, capsys):
    from lexlcm.cli import main

    out = tmp_path / "robot.yaml"
    code = main(["driver", "calibrate", "--views", str(views / "view*.png"), "--floor",
                 str(views / "floor.png"), "--board", "7x5", "--square-m", "0.03",
                 "--floor-origin", "0.25,-0.1", "--out", str(out)])
    assert code == 0
    assert "written to" in capsys.readouterr().out
    u, v = project(*FLOOR_VIEW, 0.05, 0.04)
    assert load_calibration(out).pixel_to_floor(u, v) == (pytest.approx(0.30, abs=0.003),
                                                          pytest.approx(-0.06, abs=0.003))


def test_driver_calibrate_without_its_inputs_is_one_line(capsys):
    from lexlcm.cli import main

    assert main(["driver", "calibrate", "--views", "x*.png"]) != 0
    assert "driver calibrate needs --floor, --floor-origin, --out" in capsys.readouterr().err
