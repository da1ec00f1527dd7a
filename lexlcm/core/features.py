"""Perception: the object on a green carpet, its principal-axis state, and its photometric features.

Paper section 3.2.2 and 3.2.3. From one RGB frame the robot

1. segments the object, taking green carpet as background (HSV thresholds, a
   morphological opening, the largest connected component);
2. finds the direction ``theta`` of the region's principal axis by PCA of its
   pixel coordinates and quantises it into ``n_axis_states`` (7) angle bins, plus
   one more state for an uncertain axis (a roundish region): the state space of
   the learning modules (section 3.2.3);
3. describes the region by a photometric feature vector (a normalised
   histogram): the paper's 16 x 16 UV colour histogram, an edge-orientation
   histogram (named in section 2.2, and the paper's suggested remedy for a car
   coloured like the boxes, section 3.5), or both;
4. compares feature vectors with the chi-square divergence, eq. (14).

Angles follow one convention everywhere (``docs/perception.md``): degrees,
0 = image-horizontal, positive = counter-clockwise as seen on screen (image ``y``
grows downward, so the image-coordinate angle is negated), axes folded into
``[-90, 90)``.

This module uses numpy and opencv only (no lcm, pybullet or serial).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import cv2
import numpy as np

from lexlcm.core.distance import chi_square, chi_square_to_many  # eq. (14), re-exported
from lexlcm.plugins import Param, Plugin

__all__ = [
    "chi_square",
    "chi_square_to_many",
    "principal_axis",
    "FeatureExtractor",
    "UVHistogram",
    "EdgeOrientationHistogram",
    "UVEdgeHistogram",
    "Percept",
    "Perception",
    "GreenCarpetPerception",
]


# --------------------------------------------------------------------------- eq. (14)

# --------------------------------------------------------------------------- geometry

def _fold_axis_deg(theta_deg: float) -> float:
    """An axis direction folded into ``[-90, 90)`` (theta and theta + 180 are one axis)."""
    folded = (theta_deg + 90.0) % 180.0 - 90.0
    # float modulo can return exactly 180.0 for a tiny negative argument
    return folded - 180.0 if folded >= 90.0 else folded


def _axis_from_moments(moments: dict[str, float]) -> tuple[float, float]:
    """``(theta_deg, elongation)`` from opencv region moments (PCA of the pixel coordinates)."""
    area = moments["m00"]
    # Covariance of the pixel centres, plus 1/12 on the diagonal: each pixel is a
    # unit square whose own (isotropic) covariance is I/12, so this is the
    # covariance of the region as an area. It keeps the minor eigenvalue > 0 for
    # one-pixel-thin regions, so the elongation stays finite.
    cov = np.array([[moments["mu20"], moments["mu11"]],
                    [moments["mu11"], moments["mu02"]]]) / area + np.eye(2) / 12.0
    eigenvalues, eigenvectors = np.linalg.eigh(cov)  # ascending
    vx, vy = eigenvectors[:, 1]
    # image y grows downward: negate it so that positive theta is counter-clockwise on screen
    theta = _fold_axis_deg(math.degrees(math.atan2(-vy, vx)))
    elongation = math.sqrt(eigenvalues[1] / eigenvalues[0])
    return theta, elongation


def principal_axis(mask: np.ndarray) -> tuple[float, float, tuple[float, float]]:
    """Principal axis of a region by PCA of its pixel coordinates (section 3.2.2).

    Args:
        mask: boolean ``(H, W)`` region, not empty.

    Returns:
        ``(theta_deg, elongation, (cx, cy))``: the major axis direction in
        ``[-90, 90)`` (0 = image-horizontal, positive = counter-clockwise on
        screen), ``sqrt(lambda_major / lambda_minor)`` (>= 1), and the centroid in
        pixels (x to the right, y downward).

    Raises:
        ValueError: if the mask is not 2-D or is empty.
    """
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"mask must be 2-D, got shape {mask.shape}")
    moments = cv2.moments(mask.astype(np.uint8), binaryImage=True)
    if moments["m00"] == 0:
        raise ValueError("mask is empty")
    theta, elongation = _axis_from_moments(moments)
    return theta, elongation, (moments["m10"] / moments["m00"], moments["m01"] / moments["m00"])


def _check_frame(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an RGB frame of dtype uint8 and shape (H, W, 3), got "
                         f"{rgb.dtype} {rgb.shape}")
    return rgb


def _check_region(rgb: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rgb = _check_frame(rgb)
    mask = np.asarray(mask)
    if mask.shape != rgb.shape[:2]:
        raise ValueError(f"mask shape {mask.shape} does not match frame shape {rgb.shape[:2]}")
    return rgb, mask.astype(bool, copy=False)


def _bounding_box(mask: np.ndarray, pad: int) -> tuple[int, int, int, int]:
    """``(x0, y0, x1, y1)`` of the region grown by ``pad`` pixels and clipped to the frame."""
    x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
    if w == 0 or h == 0:
        raise ValueError("mask is empty")
    height, width = mask.shape
    return max(x - pad, 0), max(y - pad, 0), min(x + w + pad, width), min(y + h + pad, height)


# --------------------------------------------------------------------------- features

class FeatureExtractor(Plugin):
    """Photometric features of an object region (section 3.2.2).

    Built from the learner's ``features:`` YAML section; the perception calls
    :meth:`extract` once per frame in which an object was found, and the
    categorisers compare the vectors with :func:`chi_square`.
    """

    plugin_kind: ClassVar[str] = "features"

    @property
    def dim(self) -> int:
        """Length of the feature vector."""
        raise NotImplementedError

    def extract(self, rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """The feature vector of the region ``mask`` of ``rgb``.

        Args:
            rgb: ``uint8`` frame, shape ``(H, W, 3)``, RGB order.
            mask: boolean region, shape ``(H, W)``, not empty.

        Returns:
            ``float64`` vector of shape ``(dim,)``, non-negative, summing to 1.

        Raises:
            ValueError: on a malformed frame or an empty mask.
        """
        raise NotImplementedError


class UVHistogram(FeatureExtractor):
    """The paper's photometric feature: UV colour histogram in YUV space.

    Pixels are converted with opencv's ``COLOR_RGB2YUV``; U and V (0..255) are
    each cut into ``bins`` equal intervals (``bin = value * bins // 256``), so
    the vector has ``bins**2`` entries, index ``iu * bins + iv``. Only the
    region's pixels count. Dropping the luminance Y makes the feature less
    sensitive to shading (not blind to it: U and V are scaled colour
    differences, so a darker shade of a colour lies nearer the grey centre).
    """

    plugin_name: ClassVar[str] = "uv_histogram"
    params: ClassVar[dict[str, Param]] = {
        "bins": Param(int, 16, "intervals per chroma axis (U and V); 16 in the paper",
                      low=1, high=256),
    }

    def __init__(self, *, bins: int = 16):
        if not 1 <= bins <= 256:
            raise ValueError(f"bins must be in [1, 256], got {bins}")
        self.bins = bins

    @property
    def dim(self) -> int:
        return self.bins * self.bins

    def extract(self, rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
        rgb, mask = _check_region(rgb, mask)
        x0, y0, x1, y1 = _bounding_box(mask, pad=0)
        yuv = cv2.cvtColor(np.ascontiguousarray(rgb[y0:y1, x0:x1]), cv2.COLOR_RGB2YUV)
        pixels = yuv[mask[y0:y1, x0:x1]]
        iu = pixels[:, 1].astype(np.intp) * self.bins // 256
        iv = pixels[:, 2].astype(np.intp) * self.bins // 256
        hist = np.bincount(iu * self.bins + iv, minlength=self.dim).astype(np.float64)
        return hist / hist.sum()


def _orientation_histogram(position: np.ndarray, weights: np.ndarray, bins: int) -> np.ndarray:
    """Circular histogram with linear votes; ``position`` in bin units, in [0, bins).

    Bin k is centred on position k: a vote at k + f gives 1 - f to bin k and f to bin k + 1.
    """
    low = np.floor(position)
    upper_share = position - low
    low = low.astype(np.intp) % bins  # position may round up to exactly `bins`
    high = (low + 1) % bins
    return (np.bincount(low, weights * (1.0 - upper_share), minlength=bins)
            + np.bincount(high, weights * upper_share, minlength=bins))


class EdgeOrientationHistogram(FeatureExtractor):
    """Magnitude-weighted histogram of gradient orientations inside the region.

    Why it separates a toy car from a box of the same colour: both have a
    silhouette, but the car has internal edges (wheels, windows, bumpers) at many
    orientations, the box only its few straight face edges. So

    * gradients are taken per colour channel (Gaussian smoothing of
      ``smoothing_sigma_px``, then Sobel 3x3) and the strongest channel wins at
      each pixel, so that edges between colours of equal brightness count; the
      smoothing makes the staircase of an unantialiased oblique edge (PyBullet's
      renderer, nearest-neighbour optics) vote near its true orientation instead
      of at 0/45/90 degrees;
    * only pixels of the region vote; the silhouette (the ring of region pixels
      whose gradient can see the carpet: ``1 + ceil(2 * smoothing_sigma_px)``
      pixels wide, Sobel's one pixel plus the smoothing kernel, which is cut at
      two standard deviations) votes with ``boundary_weight``. Silhouette
      orientations follow the pose and the perspective of the object far more
      than its kind (measured on PyBullet renders of a box and a toy car at six
      yaws), so by default only the internal edges vote. A region without
      internal edges then gets the uniform histogram (on a real camera, the
      near-uniform one of sensor noise): "no structure" is a stable description;
    * orientations are folded into [0, 180) (an edge and its reverse are one
      orientation) and vote linearly into the two nearest of ``bins`` circular
      bins, so a small rotation moves mass smoothly;
    * with ``rotation_invariant`` the histogram is measured from the region's
      dominant gradient orientation (interpolated peak of a first pass, as in
      SIFT), so that the same object gives the same vector whatever its pose on
      the carpet; otherwise bin ``k`` is centred on ``k * 180 / bins`` degrees of
      gradient orientation (0 = horizontal gradient, counter-clockwise on screen).

    On objects of a few thousand pixels this is a weak cue on its own; it is
    meant to be combined with colour (``uv_edge``).
    """

    plugin_name: ClassVar[str] = "edge_orientation"
    params: ClassVar[dict[str, Param]] = {
        "bins": Param(int, 16, "orientation bins over [0, 180) degrees", low=1, high=180),
        "boundary_weight": Param(float, 0.0, "vote weight of silhouette pixels (interior = 1)",
                                 low=0.0, high=1.0),
        "smoothing_sigma_px": Param(float, 1.0, "Gaussian smoothing before Sobel; 0 = off",
                                    low=0.0, high=5.0),
        "rotation_invariant": Param(bool, True,
                                    "measure orientations from the dominant one"),
    }

    def __init__(self, *, bins: int = 16, boundary_weight: float = 0.0,
                 smoothing_sigma_px: float = 1.0, rotation_invariant: bool = True):
        if not 1 <= bins <= 180:
            raise ValueError(f"bins must be in [1, 180], got {bins}")
        if not 0.0 <= boundary_weight <= 1.0:
            raise ValueError(f"boundary_weight must be in [0, 1], got {boundary_weight}")
        if not 0.0 <= smoothing_sigma_px <= 5.0:
            raise ValueError(f"smoothing_sigma_px must be in [0, 5], got {smoothing_sigma_px}")
        self.bins = bins
        self.boundary_weight = float(boundary_weight)
        self.smoothing_sigma_px = float(smoothing_sigma_px)
        self.rotation_invariant = bool(rotation_invariant)
        # the smoothing kernel is cut at 2 sigma, so the gradient at a pixel depends on the
        # pixels within 1 + ceil(2 sigma): that is the ring that can see the carpet
        self._blur_radius_px = math.ceil(2.0 * self.smoothing_sigma_px)
        self._ring_px = 1 + self._blur_radius_px

    @property
    def dim(self) -> int:
        return self.bins

    def _votes(self, rgb: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gradient orientation (degrees, [0, 180)) and weighted magnitude of each region pixel."""
        # margin so that smoothing and Sobel at the outline see the carpet beyond it
        x0, y0, x1, y1 = _bounding_box(mask, pad=self._ring_px)
        crop = rgb[y0:y1, x0:x1].astype(np.float32)
        if self._blur_radius_px > 0:
            size = 2 * self._blur_radius_px + 1
            crop = cv2.GaussianBlur(crop, (size, size), self.smoothing_sigma_px)
        region = mask[y0:y1, x0:x1]
        grad_x = cv2.Sobel(crop, cv2.CV_32F, 1, 0, ksize=3)  # (h, w, 3)
        grad_y = cv2.Sobel(crop, cv2.CV_32F, 0, 1, ksize=3)
        strength = grad_x * grad_x + grad_y * grad_y
        # strongest channel per pixel, by two comparisons (much faster than argmax(axis=2))
        gx, gy, best = grad_x[..., 0], grad_y[..., 0], strength[..., 0]
        for channel in (1, 2):
            stronger = strength[..., channel] > best
            gx = np.where(stronger, grad_x[..., channel], gx)
            gy = np.where(stronger, grad_y[..., channel], gy)
            best = np.where(stronger, strength[..., channel], best)
        weight = region.astype(np.float32)
        if self.boundary_weight != 1.0:
            # interior = region eroded by the ring width; outside the frame counts as inside
            # the region (erode's default border), so a frame edge is not taken for a
            # silhouette (nor has it one: the frame border is reflected, no gradient there)
            size = 2 * self._ring_px + 1
            interior = cv2.erode(weight, np.ones((size, size), np.uint8))
            weight = interior + self.boundary_weight * (weight - interior)
        votes = np.sqrt(best) * weight
        # -gy: image y grows downward, angles are counter-clockwise on screen
        angles = cv2.phase(gx, -gy, angleInDegrees=True)  # [0, 360), about 0.3 deg accurate
        voting = votes > 0  # flat pixels (most of a plain object) vote nothing
        return angles[voting].astype(np.float64) % 180.0, votes[voting].astype(np.float64)

    def extract(self, rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
        rgb, mask = _check_region(rgb, mask)
        angles, weights = self._votes(rgb, mask)
        position = angles * (self.bins / 180.0)
        hist = _orientation_histogram(position, weights, self.bins)
        if hist.sum() <= 0:
            return np.full(self.bins, 1.0 / self.bins)
        if self.rotation_invariant and self.bins >= 3:
            peak = int(hist.argmax())
            left, centre, right = hist[peak - 1], hist[peak], hist[(peak + 1) % self.bins]
            curvature = left - 2.0 * centre + right
            offset = 0.5 * (left - right) / curvature if curvature < 0 else 0.0
            # second pass measured from the dominant orientation (in bin units)
            hist = _orientation_histogram((position - (peak + offset)) % self.bins, weights,
                                          self.bins)
        return hist / hist.sum()


class UVEdgeHistogram(FeatureExtractor):
    """UV colour histogram and edge-orientation histogram, concatenated.

    ``[uv_weight * uv, (1 - uv_weight) * edge]``, renormalised. Because eq. (14)
    is homogeneous of degree one, the chi-square of two such vectors is
    ``uv_weight * chi2(uv) + (1 - uv_weight) * chi2(edge)``: ``uv_weight`` is the
    share of colour in the distance.
    """

    plugin_name: ClassVar[str] = "uv_edge"
    params: ClassVar[dict[str, Param]] = {
        "uv_bins": Param(int, 16, "intervals per chroma axis of the UV histogram",
                         low=1, high=256),
        "edge_bins": Param(int, 16, "orientation bins of the edge histogram", low=1, high=180),
        "uv_weight": Param(float, 0.5, "share of the UV histogram (edge share = 1 - this)",
                           low=0.0, high=1.0),
        "boundary_weight": EdgeOrientationHistogram.params["boundary_weight"],
        "smoothing_sigma_px": EdgeOrientationHistogram.params["smoothing_sigma_px"],
        "rotation_invariant": EdgeOrientationHistogram.params["rotation_invariant"],
    }

    def __init__(self, *, uv_bins: int = 16, edge_bins: int = 16, uv_weight: float = 0.5,
                 boundary_weight: float = 0.0, smoothing_sigma_px: float = 1.0,
                 rotation_invariant: bool = True):
        if not 0.0 <= uv_weight <= 1.0:
            raise ValueError(f"uv_weight must be in [0, 1], got {uv_weight}")
        self._uv = UVHistogram(bins=uv_bins)
        self._edge = EdgeOrientationHistogram(bins=edge_bins, boundary_weight=boundary_weight,
                                              smoothing_sigma_px=smoothing_sigma_px,
                                              rotation_invariant=rotation_invariant)
        self.uv_bins = uv_bins
        self.edge_bins = edge_bins
        self.uv_weight = float(uv_weight)
        self.boundary_weight = float(boundary_weight)
        self.smoothing_sigma_px = float(smoothing_sigma_px)
        self.rotation_invariant = bool(rotation_invariant)

    @property
    def dim(self) -> int:
        return self._uv.dim + self._edge.dim

    def extract(self, rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
        vector = np.concatenate([self.uv_weight * self._uv.extract(rgb, mask),
                                 (1.0 - self.uv_weight) * self._edge.extract(rgb, mask)])
        return vector / vector.sum()


# --------------------------------------------------------------------------- perception

@dataclass(frozen=True)
class Percept:
    """What the perception saw in one frame.

    Attributes:
        found: an object region was found.
        state: principal-axis state, ``0 .. n_axis_states - 1`` for an angle bin,
            ``n_axis_states`` for an uncertain axis, ``-1`` when not found.
        theta_deg: principal axis in ``[-90, 90)`` degrees, 0 = image-horizontal,
            positive = counter-clockwise on screen; nan when not found.
        elongation: ``sqrt(lambda_major / lambda_minor)`` (>= 1); nan when not found.
        area_px: pixels in the region (0 when not found).
        centroid: ``(x, y)`` in pixels, x to the right, y downward; nans when not found.
        features: the feature vector, or None (not found, or no extractor).
        mask: boolean ``(H, W)`` region, or None when not found.
    """

    found: bool
    state: int
    theta_deg: float
    elongation: float
    area_px: int
    centroid: tuple[float, float]
    features: np.ndarray | None = field(default=None, compare=False, repr=False)
    mask: np.ndarray | None = field(default=None, compare=False, repr=False)

    @classmethod
    def not_found(cls) -> "Percept":
        """The percept of a frame without an object."""
        return cls(found=False, state=-1, theta_deg=math.nan, elongation=math.nan,
                   area_px=0, centroid=(math.nan, math.nan))


class Perception(Plugin):
    """Turns a camera frame into a :class:`Percept` (state and features).

    The learner builds the feature extractor from its ``features:`` section and
    passes it in as runtime context; then it calls :meth:`perceive` once per
    frame. This base class owns the state quantisation of section 3.2.3: the
    axis range ``[-90, 90)`` is cut into ``n_axis_states`` equal bins, bin
    ``k = floor((theta + 90) / (180 / n_axis_states))``, after folding theta into
    ``[-90, 90)`` (so +90 and -90, the same vertical axis, both get state 0);
    a region with ``elongation < round_elongation`` gets the extra state
    ``n_axis_states`` (uncertain axis).
    """

    plugin_kind: ClassVar[str] = "perception"
    params: ClassVar[dict[str, Param]] = {
        "n_axis_states": Param(int, 7, "equal bins of the principal-axis angle (7 in the paper)",
                               low=1, high=180),
        "round_elongation": Param(float, 1.3,
                                  "below this sqrt(lambda_major/lambda_minor) the axis is "
                                  "uncertain", low=1.0, high=100.0),
    }

    def __init__(self, *, n_axis_states: int = 7, round_elongation: float = 1.3,
                 features: FeatureExtractor | None = None):
        if not 1 <= n_axis_states <= 180:
            raise ValueError(f"n_axis_states must be in [1, 180], got {n_axis_states}")
        if not 1.0 <= round_elongation:
            raise ValueError(f"round_elongation must be >= 1, got {round_elongation}")
        if features is not None and not isinstance(features, FeatureExtractor):
            raise ValueError(f"features must be a FeatureExtractor, got {type(features).__name__}")
        self.n_axis_states = n_axis_states
        self.round_elongation = float(round_elongation)
        self.features = features

    @property
    def n_states(self) -> int:
        """Number of states: the angle bins plus the uncertain-axis state."""
        return self.n_axis_states + 1

    def state_of(self, theta_deg: float, elongation: float) -> int:
        """The state of a principal axis (section 3.2.3).

        Args:
            theta_deg: axis direction in degrees (any value; folded into [-90, 90)).
            elongation: ``sqrt(lambda_major / lambda_minor)``.

        Returns:
            ``n_axis_states`` if ``elongation < round_elongation``, else the angle bin.

        Raises:
            ValueError: if an argument is nan (or theta infinite).
        """
        if math.isnan(elongation) or not math.isfinite(theta_deg):
            raise ValueError(f"state_of needs a finite theta and an elongation, got "
                             f"{theta_deg!r}, {elongation!r}")
        if elongation < self.round_elongation:
            return self.n_axis_states
        width = 180.0 / self.n_axis_states
        return min(int((_fold_axis_deg(theta_deg) + 90.0) // width), self.n_axis_states - 1)

    def perceive(self, rgb: np.ndarray) -> Percept:
        """Segment the object in ``rgb`` (uint8, ``(H, W, 3)``) and describe it."""
        raise NotImplementedError


class GreenCarpetPerception(Perception):
    """Object = the largest non-green region of the frame (section 3.2.2).

    Background is every pixel whose HSV hue lies in ``[hue_min_deg, hue_max_deg]``
    with saturation ``>= saturation_min`` and value ``>= value_min`` (too grey or
    too dark a pixel has no reliable hue, so it counts as object: tyres, black
    parts). The foreground is opened with a square ``open_kernel_px`` kernel to
    drop carpet specks (a square, unlike a disc, keeps the corners of box-shaped
    regions), a ``border_margin_px`` frame border is optionally cleared, and the
    largest 8-connected component with at least ``min_area_px`` pixels is the
    object. Its principal axis is found by PCA (:func:`principal_axis`).

    The defaults cover a PyBullet-rendered carpet (RGB (40, 140, 50) renders as
    about (37, 131, 46): hue 126 deg, saturation 0.72, value 0.48-0.51 lit and
    in shadow) and a real green carpet (hue typically 90-160 deg, saturation
    0.3-0.7, darker in shade), while keeping yellow (about 50-60 deg) and cyan
    (180 deg) objects.
    """

    plugin_name: ClassVar[str] = "green_carpet"
    params: ClassVar[dict[str, Param]] = {
        "hue_min_deg": Param(float, 70.0, "lowest carpet hue, degrees (green = 120)",
                             low=0.0, high=360.0),
        "hue_max_deg": Param(float, 170.0, "highest carpet hue, degrees", low=0.0, high=360.0),
        "saturation_min": Param(float, 0.25, "lowest carpet saturation (HSV, 0..1)",
                                low=0.0, high=1.0),
        "value_min": Param(float, 0.12, "lowest carpet brightness (HSV value, 0..1)",
                           low=0.0, high=1.0),
        "open_kernel_px": Param(int, 3, "odd size of the speck-removing opening; 0 or 1 = off",
                                low=0, high=31),
        "min_area_px": Param(int, 100, "smallest object region, in pixels", low=1),
        "border_margin_px": Param(int, 0, "frame border treated as carpet, in pixels", low=0),
        **Perception.params,
    }

    def __init__(self, *, hue_min_deg: float = 70.0, hue_max_deg: float = 170.0,
                 saturation_min: float = 0.25, value_min: float = 0.12,
                 open_kernel_px: int = 3, min_area_px: int = 100, border_margin_px: int = 0,
                 n_axis_states: int = 7, round_elongation: float = 1.3,
                 features: FeatureExtractor | None = None):
        super().__init__(n_axis_states=n_axis_states, round_elongation=round_elongation,
                         features=features)
        if not 0.0 <= hue_min_deg < hue_max_deg <= 360.0:
            raise ValueError(f"need 0 <= hue_min_deg < hue_max_deg <= 360, got "
                             f"{hue_min_deg} and {hue_max_deg}")
        for name, value in (("saturation_min", saturation_min), ("value_min", value_min)):
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value}")
        if open_kernel_px < 0 or (open_kernel_px > 1 and open_kernel_px % 2 == 0):
            raise ValueError(f"open_kernel_px must be 0, 1 or an odd size, got {open_kernel_px}")
        if min_area_px < 1:
            raise ValueError(f"min_area_px must be >= 1, got {min_area_px}")
        if border_margin_px < 0:
            raise ValueError(f"border_margin_px must be >= 0, got {border_margin_px}")
        self.hue_min_deg = float(hue_min_deg)
        self.hue_max_deg = float(hue_max_deg)
        self.saturation_min = float(saturation_min)
        self.value_min = float(value_min)
        self.open_kernel_px = open_kernel_px
        self.min_area_px = min_area_px
        self.border_margin_px = border_margin_px
        # opencv's 8-bit HSV: hue in 2-degree steps 0..179, saturation and value 0..255
        self._background_low = np.array([math.ceil(hue_min_deg / 2.0),
                                         math.ceil(saturation_min * 255.0),
                                         math.ceil(value_min * 255.0)], np.uint8)
        self._background_high = np.array([min(math.floor(hue_max_deg / 2.0), 179), 255, 255],
                                         np.uint8)
        self._open_kernel = (np.ones((open_kernel_px, open_kernel_px), np.uint8)
                             if open_kernel_px > 1 else None)

    def foreground(self, rgb: np.ndarray) -> np.ndarray:
        """``uint8`` mask (255 = not carpet) after the opening and the border margin."""
        rgb = _check_frame(rgb)
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
        foreground = cv2.bitwise_not(cv2.inRange(hsv, self._background_low,
                                                 self._background_high))
        if self._open_kernel is not None:
            foreground = cv2.morphologyEx(foreground, cv2.MORPH_OPEN, self._open_kernel)
        margin = self.border_margin_px
        if margin > 0:
            foreground[:margin] = 0
            foreground[-margin:] = 0
            foreground[:, :margin] = 0
            foreground[:, -margin:] = 0
        return foreground

    def perceive(self, rgb: np.ndarray) -> Percept:
        """Segment the object in ``rgb`` and return its state and features.

        Args:
            rgb: ``uint8`` frame, shape ``(H, W, 3)``, RGB order.

        Returns:
            The percept; ``Percept.not_found()`` when no region of at least
            ``min_area_px`` pixels remains.
        """
        rgb = _check_frame(rgb)
        count, labels, stats, _ = cv2.connectedComponentsWithStats(
            self.foreground(rgb), connectivity=8, ltype=cv2.CV_32S)
        if count < 2:
            return Percept.not_found()
        areas = stats[1:, cv2.CC_STAT_AREA]
        label = int(areas.argmax()) + 1
        area = int(areas[label - 1])
        if area < self.min_area_px:
            return Percept.not_found()
        mask = labels == label
        x, y, w, h = (int(v) for v in stats[label, :4])
        moments = cv2.moments(mask[y:y + h, x:x + w].view(np.uint8), binaryImage=True)
        theta, elongation = _axis_from_moments(moments)
        centroid = (x + moments["m10"] / moments["m00"], y + moments["m01"] / moments["m00"])
        features = self.features.extract(rgb, mask) if self.features is not None else None
        return Percept(found=True, state=self.state_of(theta, elongation), theta_deg=theta,
                       elongation=elongation, area_px=area, centroid=centroid,
                       features=features, mask=mask)
