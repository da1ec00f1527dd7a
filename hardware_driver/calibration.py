"""Camera calibration from chessboard views: intrinsics, distortion, and the floor homography.

``lexlcm driver calibrate`` runs :func:`calibrate` and writes its
:class:`Calibration` as YAML; ``driver.calibration_file`` makes the driver
load it. The intrinsics and distortion come from OpenCV's
``calibrateCamera`` over several views of the board in different poses. The
ground-plane homography maps an undistorted image point to floor coordinates
in the robot frame (x forward, y left, metres, origin at the robot centre):
it is measured from one more view with the board lying still at a known
place, raised to the height of an object's centre (``driver.object_height_m``,
e.g. on a box), so that it maps an object's image centroid straight to where
the object stands; the reward is the distance between two such points
(docs/hardware.md, "Calibration").
"""

from __future__ import annotations

import glob
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from lexlcm.errors import HardwareError

__all__ = ["Calibration", "board_points", "find_corners", "calibrate", "load_calibration"]


@dataclass(frozen=True)
class Calibration:
    """What the driver needs from a calibration.

    Attributes:
        width, height: image size the calibration is for.
        camera_matrix: 3x3 ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``.
        distortion: OpenCV's ``(k1, k2, p1, p2, k3)``.
        floor_homography: 3x3, undistorted pixel -> floor metres (robot frame).
        rms_px: the reprojection error of the intrinsic fit.
    """

    width: int
    height: int
    camera_matrix: np.ndarray
    distortion: np.ndarray
    floor_homography: np.ndarray
    rms_px: float

    def undistort(self, u: float, v: float) -> tuple[float, float]:
        """The pixel an ideal pinhole camera with the same matrix would have seen."""
        import cv2

        point = np.array([[[u, v]]], np.float64)
        out = cv2.undistortPoints(point, self.camera_matrix, self.distortion,
                                  P=self.camera_matrix)
        return float(out[0, 0, 0]), float(out[0, 0, 1])

    def pixel_to_floor(self, u: float, v: float) -> tuple[float, float] | None:
        """Floor point (x, y) in metres of an image point; None at or beyond the horizon."""
        x, y = self.undistort(u, v)
        p = self.floor_homography @ np.array([x, y, 1.0])
        if p[2] <= 1e-12:
            return None
        return float(p[0] / p[2]), float(p[1] / p[2])

    def to_dict(self) -> dict:
        return {"width": self.width, "height": self.height,
                "camera_matrix": self.camera_matrix.tolist(),
                "distortion": self.distortion.ravel().tolist(),
                "floor_homography": self.floor_homography.tolist(),
                "rms_px": float(self.rms_px)}

    def save(self, path: str | Path) -> None:
        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))


def load_calibration(path: str | Path) -> Calibration:
    """Read a file written by :meth:`Calibration.save`.

    Raises:
        HardwareError: missing file, or a key missing or of the wrong shape (named).
    """
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as e:
        raise HardwareError(f"driver.calibration_file: cannot read {path}: {e}") from e
    except yaml.YAMLError as e:
        raise HardwareError(f"driver.calibration_file: {path} is not YAML: {e}") from e
    if not isinstance(data, dict):
        raise HardwareError(f"driver.calibration_file: {path} is not a mapping")
    shapes = {"camera_matrix": (3, 3), "distortion": (5,), "floor_homography": (3, 3)}
    arrays = {}
    for key, shape in shapes.items():
        try:
            arrays[key] = np.asarray(data[key], dtype=np.float64).reshape(shape)
        except (KeyError, ValueError, TypeError) as e:
            raise HardwareError(f"{path}: {key}: expected numbers of shape {shape}") from e
    try:
        width, height = int(data["width"]), int(data["height"])
    except (KeyError, ValueError, TypeError) as e:
        raise HardwareError(f"{path}: width/height: expected integers") from e
    return Calibration(width, height, arrays["camera_matrix"], arrays["distortion"],
                       arrays["floor_homography"], float(data.get("rms_px", 0.0)))


def board_points(columns: int, rows: int, square_m: float) -> np.ndarray:
    """The inner corners on the board's own plane, row by row, as OpenCV finds them: (N, 3)."""
    grid = np.zeros((rows * columns, 3), np.float32)
    grid[:, :2] = np.mgrid[0:columns, 0:rows].T.reshape(-1, 2) * square_m
    return grid


def find_corners(gray: np.ndarray, columns: int, rows: int) -> np.ndarray | None:
    """Sub-pixel inner corners of a ``columns`` x ``rows`` chessboard, (N, 1, 2); None if not found."""
    import cv2

    found, corners = cv2.findChessboardCorners(gray, (columns, rows))
    if not found:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    return cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), criteria)


def _gray(path: str) -> np.ndarray:
    import cv2

    image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise HardwareError(f"calibration: cannot read image {path!r}")
    return image


def calibrate(view_glob: str, floor_image: str, *, columns: int, rows: int, square_m: float,
              floor_origin_m: tuple[float, float], floor_yaw_deg: float = 0.0) -> Calibration:
    """Calibrate from chessboard images.

    Args:
        view_glob: images of the board in several poses (at least 3 where it is found).
        floor_image: the board lying at the object-centre height at a known place.
        columns, rows: inner corners per row and per column.
        square_m: side of one square.
        floor_origin_m: robot-frame floor position of the board's first inner corner.
        floor_yaw_deg: angle of the board's row direction from the robot's x axis.

    Raises:
        HardwareError: too few usable views, or the board not found in ``floor_image``.
    """
    import cv2

    paths = sorted(glob.glob(view_glob))
    object_points, image_points, size = [], [], None
    board = board_points(columns, rows, square_m)
    for path in paths:
        gray = _gray(path)
        if size is not None and gray.shape[::-1] != size:
            raise HardwareError(f"calibration: {path} is {gray.shape[1]}x{gray.shape[0]}, the "
                                f"others {size[0]}x{size[1]}")
        size = gray.shape[::-1]
        corners = find_corners(gray, columns, rows)
        if corners is not None:
            object_points.append(board)
            image_points.append(corners)
    if len(image_points) < 3:
        raise HardwareError(f"calibration: a {columns}x{rows} board was found in "
                            f"{len(image_points)} of the {len(paths)} images matching "
                            f"{view_glob!r}; at least 3 are needed")
    rms, matrix, distortion, _, _ = cv2.calibrateCamera(object_points, image_points, size,
                                                        None, None)
    gray = _gray(floor_image)
    if gray.shape[::-1] != size:
        raise HardwareError(f"calibration: {floor_image} is not {size[0]}x{size[1]}")
    corners = find_corners(gray, columns, rows)
    if corners is None:
        raise HardwareError(f"calibration: no {columns}x{rows} board in {floor_image}")
    undistorted = cv2.undistortPoints(corners, matrix, distortion, P=matrix).reshape(-1, 2)
    yaw = np.radians(floor_yaw_deg)
    rotation = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    floor = board[:, :2].astype(np.float64) @ rotation.T + np.asarray(floor_origin_m)
    homography, _ = cv2.findHomography(undistorted, floor)
    if homography is None:
        raise HardwareError(f"calibration: no floor homography from {floor_image}")
    return Calibration(int(size[0]), int(size[1]), matrix, distortion.ravel()[:5],
                       homography, float(rms))
