"""Watching the object frame by frame: lost (not found N times running) and at rest (still N times running).

The real robot has no ground truth: whether the object is lost and when a
kicked object has stopped rolling are judged from what the learner's own
perception (:class:`lexlcm.core.features.Perception`) finds in each frame.
:class:`ObjectWatch` keeps the two run-length counters; it does no image work
itself and imports nothing but math.
"""

from __future__ import annotations

import math

__all__ = ["ObjectWatch"]


class ObjectWatch:
    """Run-length counters over per-frame detections of one object.

    Args:
        lost_frames: the object is lost once it was not found in this many
            consecutive frames.
        settle_frames: the object is at rest once its centroid stayed within
            ``settle_px`` of one place for this many frames running (after the first).
        settle_px: the stillness threshold, pixels.

    Attributes:
        misses: consecutive frames without the object (0 after a detection).
        still: consecutive frames in which the found object stayed within ``settle_px``
            of where it was when the count began (a slow roll of less than
            ``settle_px`` a frame drifts out of it, so it is not taken for rest).
        centroid: the last centroid found, ``(x, y)`` pixels, or None.
        frames: frames seen since the last :meth:`restart`.
    """

    def __init__(self, *, lost_frames: int, settle_frames: int, settle_px: float):
        if lost_frames < 1 or settle_frames < 1:
            raise ValueError(f"lost_frames and settle_frames must be >= 1, got "
                             f"{lost_frames} and {settle_frames}")
        if settle_px < 0:
            raise ValueError(f"settle_px must be >= 0, got {settle_px}")
        self.lost_frames = lost_frames
        self.settle_frames = settle_frames
        self.settle_px = float(settle_px)
        self.centroid: tuple[float, float] | None = None
        self.restart()

    def restart(self) -> None:
        """Start counting afresh (after a motion ended); the last centroid is kept."""
        self.misses = 0
        self.still = 0
        self.frames = 0
        self._anchor: tuple[float, float] | None = None

    def update(self, found: bool, centroid: tuple[float, float] | None = None) -> None:
        """Count one frame: whether the object was found, and where."""
        self.frames += 1
        if not found or centroid is None or any(math.isnan(c) for c in centroid):
            self.misses += 1
            self.still = 0
            self._anchor = None
            return
        self.misses = 0
        self.centroid = (float(centroid[0]), float(centroid[1]))
        if self._anchor is not None and math.dist(self.centroid, self._anchor) <= self.settle_px:
            self.still += 1
        else:
            self.still = 0
            self._anchor = self.centroid

    @property
    def lost(self) -> bool:
        """Not found in ``lost_frames`` consecutive frames."""
        return self.misses >= self.lost_frames

    @property
    def settled(self) -> bool:
        """Found, and within ``settle_px`` of one place, for ``settle_frames`` frames running."""
        return self.still >= self.settle_frames
