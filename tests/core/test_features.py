"""Perception and photometric features (lexlcm.core.features), on drawn images.

Angles follow docs/perception.md: degrees, 0 = image-horizontal, positive =
counter-clockwise on screen. Shapes are drawn with explicit geometry (not
cv2.ellipse's own angle convention) so that the expected angle is known by
construction.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from lexlcm.core.features import (
    EdgeOrientationHistogram,
    FeatureExtractor,
    GreenCarpetPerception,
    Perception,
    UVEdgeHistogram,
    UVHistogram,
    chi_square,
    chi_square_to_many,
    principal_axis,
)
from lexlcm.errors import ConfigError
from lexlcm.plugins import build, registered

HEIGHT, WIDTH = 240, 320
CARPET = (40, 140, 50)   # the PyBullet carpet colour
RED = (200, 40, 40)
DARK = (30, 30, 30)


def green_frame() -> np.ndarray:
    frame = np.empty((HEIGHT, WIDTH, 3), np.uint8)
    frame[:] = CARPET
    return frame


def draw_ellipse(frame: np.ndarray, theta_deg: float, semi_major: float, semi_minor: float,
                 centre: tuple[float, float] = (160.0, 120.0), colour=RED) -> np.ndarray:
    """Fill an ellipse whose major axis is at theta_deg, counter-clockwise on screen."""
    t = np.linspace(0.0, 2.0 * np.pi, 720, endpoint=False)
    c, s = math.cos(math.radians(theta_deg)), math.sin(math.radians(theta_deg))
    u, v = semi_major * np.cos(t), semi_minor * np.sin(t)
    x = centre[0] + u * c - v * s
    y = centre[1] - (u * s + v * c)  # screen y grows downward
    points = np.round(np.stack([x, y], axis=1) * 16).astype(np.int32)  # 4 fractional bits
    cv2.fillPoly(frame, [points], colour, lineType=cv2.LINE_8, shift=4)
    return frame


def axis_difference(a: float, b: float) -> float:
    """Smallest difference between two axis directions (period 180 degrees)."""
    return abs((a - b + 90.0) % 180.0 - 90.0)


def perception(**kwargs) -> GreenCarpetPerception:
    return GreenCarpetPerception(features=kwargs.pop("features", UVHistogram()), **kwargs)


# --------------------------------------------------------------------------- axis and state

# Bin edges for 7 states over [-90, 90): -90 + k * 180/7 = -90, -64.29, -38.57, -12.86,
# 12.86, 38.57, 64.29 (90 folds to -90). State = floor((theta + 90) / 25.714):
#   -88 -> 2/25.7 = 0.08 -> 0;  -80 -> 0.39 -> 0;  -50 -> 1.56 -> 1;  -25 -> 2.53 -> 2;
#     0 -> 3.50 -> 3;  25 -> 4.47 -> 4;  50 -> 5.44 -> 5;  80 -> 6.61 -> 6;  88 -> 6.92 -> 6.
@pytest.mark.parametrize("theta, state", [
    (-88.0, 0), (-80.0, 0), (-50.0, 1), (-25.0, 2), (0.0, 3), (25.0, 4), (50.0, 5),
    (80.0, 6), (88.0, 6),
], ids=lambda v: str(v))
def test_rotated_ellipse_gives_its_axis_and_state(theta, state):
    percept = perception().perceive(draw_ellipse(green_frame(), theta, 60, 20))
    assert percept.found
    assert axis_difference(percept.theta_deg, theta) < 3.0
    assert -90.0 <= percept.theta_deg < 90.0
    assert percept.state == state


def test_ellipse_elongation_is_axis_ratio():
    # filled ellipse with semi-axes a, b: variances a^2/4 and b^2/4, so
    # sqrt(lambda_major / lambda_minor) = a / b = 60 / 20 = 3
    percept = perception().perceive(draw_ellipse(green_frame(), 30.0, 60, 20))
    assert percept.elongation == pytest.approx(3.0, rel=0.03)
    # area pi * a * b = 3770 px; fillPoly also fills the pixels the outline passes
    # through, about half a pixel more all round: pi * 60.5 * 20.5 = 3896 px
    assert percept.area_px == pytest.approx(math.pi * 60.5 * 20.5, rel=0.02)
    assert percept.centroid == pytest.approx((160.0, 120.0), abs=0.5)


def test_vertical_axis_gets_one_state_whichever_way_round():
    """Regression: +90 and -90 are the same axis; they must not land in bins 6 and 0."""
    # an exactly symmetric upright bar: mu11 = 0, the major eigenvector is (0, +-1),
    # atan2 gives +90 or -90, both folded to -90
    frame = cv2.rectangle(green_frame(), (145, 60), (174, 179), RED, -1)
    percept = perception().perceive(frame)
    assert percept.theta_deg == -90.0
    assert percept.state == 0
    p = perception()
    assert p.state_of(90.0, 3.0) == p.state_of(-90.0, 3.0) == p.state_of(270.0, 3.0) == 0
    assert p.state_of(89.9, 3.0) == 6
    assert p.state_of(-89.9, 3.0) == 0


def test_state_of_counts_and_uncertain_axis():
    p = perception()
    assert p.n_states == 8
    assert p.state_of(0.0, 1.29) == 7          # below round_elongation = 1.3
    assert p.state_of(0.0, 1.3) == 3           # at the threshold the axis counts
    assert p.state_of(12.8, 2.0) == 3 and p.state_of(12.9, 2.0) == 4  # edge at 12.857
    coarse = perception(n_axis_states=3)       # bins of 60 degrees
    assert [coarse.state_of(t, 2.0) for t in (-89, -31, -29, 29, 31, 89)] == [0, 0, 1, 1, 2, 2]
    assert coarse.state_of(0.0, 1.0) == 3
    with pytest.raises(ValueError):
        p.state_of(math.nan, 2.0)


def test_disc_gives_the_uncertain_state():
    frame = cv2.circle(green_frame(), (160, 120), 30, RED, -1)
    percept = perception().perceive(frame)
    assert percept.found
    assert percept.elongation < 1.05
    assert percept.state == 7


def test_principal_axis_of_a_one_pixel_line_is_finite():
    # the pixel-area term I/12 keeps lambda_minor > 0: a 41 x 1 line has variances
    # (41^2 - 1)/12 + 1/12 = 140.08 and 1/12, elongation sqrt(41^2) = 41
    mask = np.zeros((HEIGHT, WIDTH), bool)
    mask[100, 50:91] = True
    theta, elongation, centroid = principal_axis(mask)
    assert theta == pytest.approx(0.0, abs=1e-9)
    assert elongation == pytest.approx(41.0)
    assert centroid == pytest.approx((70.0, 100.0))


# --------------------------------------------------------------------------- segmentation

def test_empty_green_frame_finds_nothing():
    percept = perception().perceive(green_frame())
    assert percept.found is False and percept.state == -1 and percept.area_px == 0
    assert math.isnan(percept.theta_deg) and math.isnan(percept.elongation)
    assert percept.features is None and percept.mask is None


def speckled_frame() -> np.ndarray:
    frame = green_frame()
    rng = np.random.default_rng(3)
    for x, y in zip(rng.integers(0, WIDTH, 200), rng.integers(0, HEIGHT, 200)):
        frame[y, x] = (230, 230, 230)                     # single-pixel specks
    for x, y in zip(rng.integers(10, WIDTH - 10, 8), rng.integers(10, HEIGHT - 10, 8)):
        frame[y:y + 6, x:x + 6] = (120, 60, 20)           # 36-px blobs < min_area_px = 100
    return frame


def test_small_specks_are_not_an_object():
    assert perception().perceive(speckled_frame()).found is False
    # the same frame with opening and area filter switched off does contain "objects",
    # so the two steps above are what rejected them
    assert perception(open_kernel_px=0, min_area_px=1).perceive(speckled_frame()).found


def test_largest_region_is_the_object():
    frame = draw_ellipse(green_frame(), -30.0, 50, 15, centre=(100.0, 120.0))
    cv2.rectangle(frame, (250, 20), (269, 39), (20, 20, 200), -1)  # 400 px blue square
    percept = perception().perceive(frame)
    assert percept.centroid == pytest.approx((100.0, 120.0), abs=0.5)
    assert axis_difference(percept.theta_deg, -30.0) < 3.0
    assert percept.mask.shape == (HEIGHT, WIDTH) and percept.mask.sum() == percept.area_px


def shaded_noisy(frame: np.ndarray) -> np.ndarray:
    """Brightness falling to 55% across the frame plus sensor noise (sigma 6)."""
    shade = np.linspace(1.0, 0.55, WIDTH)[None, :, None]
    noise = np.random.default_rng(7).normal(0.0, 6.0, frame.shape)
    return np.clip(frame * shade + noise, 0, 255).astype(np.uint8)


def textured_carpet(frame: np.ndarray) -> np.ndarray:
    """A real-looking carpet: per-pixel hue 95-150 deg, saturation 0.35-0.65, value 0.3-0.8."""
    rng = np.random.default_rng(11)
    hsv = np.stack([rng.uniform(95, 150, frame.shape[:2]) / 2,
                    rng.uniform(0.35, 0.65, frame.shape[:2]) * 255,
                    rng.uniform(0.3, 0.8, frame.shape[:2]) * 255], axis=2).astype(np.uint8)
    carpet = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    on_object = np.any(frame != CARPET, axis=2)
    carpet[on_object] = frame[on_object]
    return carpet


@pytest.mark.parametrize("background", [shaded_noisy, textured_carpet],
                         ids=["shaded_noisy", "textured_carpet"])
def test_segmentation_copes_with_shading_and_carpet_texture(background):
    frame = background(draw_ellipse(green_frame(), 35.0, 50, 18))
    percept = perception().perceive(frame)
    assert percept.found
    assert axis_difference(percept.theta_deg, 35.0) < 3.0
    assert percept.area_px == pytest.approx(math.pi * 50 * 18, rel=0.1)


def test_border_margin_ignores_a_strip_at_the_frame_edge():
    frame = green_frame()
    frame[:, :5] = (200, 200, 200)  # 5 x 240 = 1200 px along the left edge
    assert perception().perceive(frame).found
    assert not perception(border_margin_px=8).perceive(frame).found


def test_bad_frames_are_refused():
    with pytest.raises(ValueError, match="uint8"):
        perception().perceive(green_frame().astype(np.float32))
    with pytest.raises(ValueError, match="mask shape"):
        UVHistogram().extract(green_frame(), np.ones((10, 10), bool))
    with pytest.raises(ValueError, match="empty"):
        UVHistogram().extract(green_frame(), np.zeros((HEIGHT, WIDTH), bool))


# --------------------------------------------------------------------------- UV histogram

def test_uv_histogram_of_a_uniform_region_is_one_bin():
    # opencv RGB2YUV for (R, G, B) = (200, 40, 40):
    #   Y = 0.299*200 + 0.587*40 + 0.114*40 = 59.8 + 23.48 + 4.56 = 87.84
    #   U = 0.492*(B - Y) + 128 = 0.492*(-47.84) + 128 = 104.46 -> 104
    #   V = 0.877*(R - Y) + 128 = 0.877*112.16 + 128 = 226.36 -> 226
    # 16 bins of 16 levels: iu = 104 // 16 = 6, iv = 226 // 16 = 14, index 6*16 + 14 = 110
    frame = cv2.rectangle(green_frame(), (100, 80), (199, 159), RED, -1)
    percept = perception().perceive(frame)
    assert percept.area_px == 100 * 80  # the carpet around it does not count
    expected = np.zeros(256)
    expected[110] = 1.0
    np.testing.assert_array_equal(percept.features, expected)
    # 4 bins of 64 levels: iu = 104 * 4 // 256 = 1, iv = 226 * 4 // 256 = 3, index 1*4 + 3 = 7
    coarse = UVHistogram(bins=4).extract(frame, percept.mask)
    assert coarse.shape == (16,) and coarse[7] == 1.0


def test_uv_histogram_counts_pixel_shares():
    # half red, half dark grey (30, 30, 30): grey has U = V = 128 -> bin 8*16 + 8 = 136
    frame = green_frame()
    frame[80:160, 100:150] = RED
    frame[80:160, 150:200] = DARK
    mask = np.zeros((HEIGHT, WIDTH), bool)
    mask[80:160, 100:200] = True
    hist = UVHistogram().extract(frame, mask)
    assert hist[110] == 0.5 and hist[136] == 0.5 and hist.sum() == 1.0


# --------------------------------------------------------------------------- chi-square, eq. (14)

def test_chi_square_hand_worked():
    # a = [0.5, 0.5, 0], b = [0.25, 0.25, 0.5]:
    #   0.25^2/0.75 + 0.25^2/0.75 + 0.5^2/0.5 = 1/12 + 1/12 + 1/2 = 2/3
    assert chi_square([0.5, 0.5, 0.0], [0.25, 0.25, 0.5]) == pytest.approx(2.0 / 3.0)
    # a = [0.5, 0.5, 0, 0], b = [0.5, 0, 0.5, 0]: 0 + 0.25/0.5 + 0.25/0.5 + (0/0 -> 0) = 1
    assert chi_square([0.5, 0.5, 0.0, 0.0], [0.5, 0.0, 0.5, 0.0]) == pytest.approx(1.0)


def test_chi_square_properties():
    rng = np.random.default_rng(0)
    a, b = rng.dirichlet(np.ones(20)), rng.dirichlet(np.ones(20))
    assert chi_square(a, b) == pytest.approx(chi_square(b, a))
    assert chi_square(a, a) == 0.0
    assert 0.0 < chi_square(a, b) < 2.0
    # disjoint normalised histograms: sum a_i + sum b_j = 2
    assert chi_square([0.2, 0.8, 0.0, 0.0], [0.0, 0.0, 0.3, 0.7]) == pytest.approx(2.0)
    assert chi_square(np.zeros(5), np.zeros(5)) == 0.0
    with pytest.raises(ValueError):
        chi_square(np.ones(3), np.ones(4))


def test_chi_square_to_many_equals_the_loop():
    rng = np.random.default_rng(1)
    x = rng.dirichlet(np.ones(256))
    centres = rng.dirichlet(np.ones(256), size=9)
    centres[3] = x
    centres[5, :128] = 0.0  # zeros where x is also zero below
    x_sparse = x.copy()
    x_sparse[:64] = 0.0
    for vector in (x, x_sparse):
        distances = chi_square_to_many(vector, centres)
        assert distances.shape == (9,)
        np.testing.assert_allclose(distances, [chi_square(vector, c) for c in centres],
                                   rtol=1e-12)
    assert chi_square_to_many(x, centres)[3] == 0.0
    assert chi_square_to_many(x, np.empty((0, 256))).shape == (0,)
    with pytest.raises(ValueError):
        chi_square_to_many(x, centres[:, :10])


# --------------------------------------------------------------------------- edge histogram

def box_and_car() -> tuple[np.ndarray, np.ndarray]:
    """A red box with a dark side band, and a red 'car' with two dark wheels.

    Same colours in nearly the same shares (band 140 x 20 = 2800 px, wheels
    2 * pi * 21^2 = 2771 px), so only the edges tell them apart.
    """
    box = cv2.rectangle(green_frame(), (90, 85), (229, 154), RED, -1)
    cv2.rectangle(box, (90, 135), (229, 154), DARK, -1)
    car = cv2.rectangle(green_frame(), (90, 85), (229, 154), RED, -1)
    cv2.circle(car, (125, 120), 21, DARK, -1)
    cv2.circle(car, (195, 120), 21, DARK, -1)
    return box, car


def rotated(frame: np.ndarray, degrees: float) -> np.ndarray:
    matrix = cv2.getRotationMatrix2D((WIDTH / 2, HEIGHT / 2), degrees, 1.0)
    return cv2.warpAffine(frame, matrix, (WIDTH, HEIGHT), flags=cv2.INTER_NEAREST,
                          borderValue=CARPET)


def features_of(frame: np.ndarray, extractor: FeatureExtractor) -> np.ndarray:
    return perception(features=extractor).perceive(frame).features


def test_edge_histogram_tells_a_box_from_a_car_of_the_same_colours():
    box, car = box_and_car()
    uv, edges = UVHistogram(), EdgeOrientationHistogram()
    assert chi_square(features_of(box, uv), features_of(car, uv)) < 0.01
    box_edges, car_edges = features_of(box, edges), features_of(car, edges)
    assert box_edges.shape == (16,) and box_edges.sum() == pytest.approx(1.0)
    # the box's one straight internal edge (horizontal, so a vertical gradient) puts
    # nearly all its mass in one bin; the wheels spread theirs over all orientations
    assert box_edges.max() > 0.8
    assert car_edges.max() < 0.5
    assert chi_square(box_edges, car_edges) > 0.5


def test_rotation_invariant_edge_histogram_follows_the_object_not_its_pose():
    box, car = box_and_car()
    invariant = EdgeOrientationHistogram()
    car_turned = features_of(rotated(car, 30.0), invariant)
    assert chi_square(features_of(car, invariant), car_turned) < 0.15
    assert chi_square(features_of(rotated(box, 30.0), invariant), car_turned) > 0.5
    # measured in image axes instead, the box's single peak moves with the pose:
    # from bin 8 (90 deg gradient) to 120 deg = bin 10.7 (votes in bins 10 and 11)
    fixed = EdgeOrientationHistogram(rotation_invariant=False)
    assert features_of(box, fixed).argmax() == 8
    assert features_of(rotated(box, 30.0), fixed)[[10, 11]].sum() > 0.6


def test_edge_histogram_orientation_convention_and_silhouette_weight():
    # top half red, bottom half blue: one horizontal internal edge; its gradient points
    # straight down the image, i.e. atan2(-gy, gx) = -90 = 90 (mod 180) -> bin 90/11.25 = 8
    frame = green_frame()
    frame[60:120, 80:240] = RED
    frame[120:180, 80:240] = (40, 40, 200)
    mask = np.zeros((HEIGHT, WIDTH), bool)
    mask[60:180, 80:240] = True
    interior_only = EdgeOrientationHistogram(rotation_invariant=False)
    hist = interior_only.extract(frame, mask)
    assert hist[8] > 0.99
    # with the silhouette voting fully, the long top and bottom outline (160 px each)
    # add to bin 8 and the short sides (120 px each) add a peak at bin 0
    with_outline = EdgeOrientationHistogram(rotation_invariant=False, boundary_weight=1.0)
    hist = with_outline.extract(frame, mask)
    assert hist[0] > 0.15 and hist[8] > 0.5


def test_region_without_edges_gets_the_uniform_histogram():
    frame = cv2.rectangle(green_frame(), (100, 80), (199, 159), RED, -1)
    mask = np.zeros((HEIGHT, WIDTH), bool)
    mask[80:160, 100:200] = True
    np.testing.assert_allclose(EdgeOrientationHistogram().extract(frame, mask), np.full(16, 1 / 16))


def test_uv_edge_is_the_weighted_concatenation():
    box, car = box_and_car()
    mask_box = perception().perceive(box).mask
    mask_car = perception().perceive(car).mask
    combined = UVEdgeHistogram(uv_weight=0.3)
    assert combined.dim == 256 + 16
    f_box, f_car = combined.extract(box, mask_box), combined.extract(car, mask_car)
    assert f_box.sum() == pytest.approx(1.0)
    uv, edges = UVHistogram(), EdgeOrientationHistogram()
    np.testing.assert_allclose(f_box[:256], 0.3 * uv.extract(box, mask_box))
    np.testing.assert_allclose(f_box[256:], 0.7 * edges.extract(box, mask_box))
    # eq. (14) is homogeneous of degree 1: chi2 = 0.3 * chi2_uv + 0.7 * chi2_edge
    expected = (0.3 * chi_square(uv.extract(box, mask_box), uv.extract(car, mask_car))
                + 0.7 * chi_square(edges.extract(box, mask_box), edges.extract(car, mask_car)))
    assert chi_square(f_box, f_car) == pytest.approx(expected)


# --------------------------------------------------------------------------- plugins

@pytest.mark.parametrize("name, dim", [("uv_histogram", 256), ("edge_orientation", 16),
                                       ("uv_edge", 272)])
def test_feature_plugins_are_registered_and_buildable(name, dim):
    assert name in registered("features")
    extractor = build("features", {"type": name}, key_path="learner.features")
    assert isinstance(extractor, FeatureExtractor) and extractor.dim == dim
    rebuilt = build("features", extractor.to_dict(), key_path="learner.features")
    assert rebuilt.to_dict() == extractor.to_dict()
    frame = draw_ellipse(green_frame(), 20.0, 50, 20)
    vector = rebuilt.extract(frame, perception().perceive(frame).mask)
    assert vector.shape == (dim,) and vector.sum() == pytest.approx(1.0)


@pytest.mark.parametrize("raw, key", [
    ({"type": "uv_histogram", "bins": 0}, "learner.features.bins"),
    ({"type": "edge_orientation", "boundary_weight": 1.5}, "learner.features.boundary_weight"),
    ({"type": "uv_edge", "uv_weight": -0.1}, "learner.features.uv_weight"),
    ({"type": "uv_histogram", "bins": "many"}, "learner.features.bins"),
], ids=["bins_zero", "boundary_weight_high", "uv_weight_negative", "bins_string"])
def test_bad_feature_params_name_their_key(raw, key):
    with pytest.raises(ConfigError) as caught:
        build("features", raw, key_path="learner.features")
    assert caught.value.key_path == key
    assert key in str(caught.value)


def test_perception_plugin_is_registered_and_buildable():
    assert "green_carpet" in registered("perception")
    features = build("features", {"type": "uv_histogram"}, key_path="learner.features")
    p = build("perception", {"type": "green_carpet", "min_area_px": 50},
              key_path="learner.perception", features=features)
    assert isinstance(p, Perception) and p.min_area_px == 50 and p.n_states == 8
    assert p.to_dict()["type"] == "green_carpet" and "features" not in p.to_dict()
    frame = draw_ellipse(green_frame(), 0.0, 40, 12)
    assert p.perceive(frame).features.shape == (256,)


@pytest.mark.parametrize("raw, key", [
    ({"type": "green_carpet", "saturation_min": 2.0}, "learner.perception.saturation_min"),
    ({"type": "green_carpet", "round_elongation": 0.5}, "learner.perception.round_elongation"),
    ({"type": "green_carpet", "min_area_px": 0}, "learner.perception.min_area_px"),
    # constructor-level checks arrive as ConfigError on the section
    ({"type": "green_carpet", "hue_min_deg": 170.0, "hue_max_deg": 70.0}, "learner.perception"),
    ({"type": "green_carpet", "open_kernel_px": 4}, "learner.perception"),
], ids=["saturation_high", "round_below_one", "area_zero", "hue_order", "even_kernel"])
def test_bad_perception_params_name_their_key(raw, key):
    with pytest.raises(ConfigError) as caught:
        build("perception", raw, key_path="learner.perception", features=UVHistogram())
    assert caught.value.key_path == key
