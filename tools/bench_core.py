#!/usr/bin/env python3
"""Benchmark of the learning core: features per frame, adaptive-network queries.

Prints, for a 320x240 frame rendered in the PyBullet world (or a drawn one with
--drawn), the time of perception with each feature plugin, and the time of one
adaptive-network query (eqs. 8-9, 14) against J = 100, 1 000 and 10 000 units of
256 dimensions, beside the plain dense numpy chi-square (eq. 14) from the same input
to the same units, the floor any query of that size stands on. Figures are medians
over repeats on this machine; nothing is asserted.

    python tools/bench_core.py [--repeats N] [--drawn]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np


def median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def plain_chi_square(x: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Eq. (14) from ``x`` to every row of ``centres``, dense, in plain numpy."""
    total = x + centres
    return np.divide((x - centres) ** 2, total, out=np.zeros_like(total),
                     where=total != 0).sum(axis=1)


def frame(drawn: bool) -> np.ndarray:
    if drawn:
        import cv2

        rgb = np.zeros((240, 320, 3), np.uint8)
        rgb[:] = (37, 131, 46)
        cv2.ellipse(rgb, (160, 130), (60, 25), 30, 0, 360, (200, 40, 30), -1)
        return rgb
    from bullet_world.world import World

    with World(seed=0) as world:
        return world.start_trial("car", 0).rgb


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--drawn", action="store_true", help="a drawn frame, no PyBullet")
    args = parser.parse_args(argv)
    from lexlcm import plugins

    rgb = frame(args.drawn)
    print("features per 320x240 frame (segmentation + principal axis + features), median ms")
    for ftype in ("uv_histogram", "edge_orientation", "uv_edge"):
        features = plugins.build("features", {"type": ftype}, key_path="features")
        perception = plugins.build("perception", {"type": "green_carpet"}, key_path="perception",
                                   features=features)
        percept = perception.perceive(rgb)
        assert percept.found, "no object in the benchmark frame"
        print(f"  {ftype:18s} {median_ms(lambda: perception.perceive(rgb), args.repeats):7.3f} ms"
              f"  (object {percept.area_px} px, state {percept.state})")
    print("adaptive network query (outputs for one 256-dim input) | plain numpy chi-square "
          "to the same units, median ms")
    rng = np.random.default_rng(0)
    for units in (100, 1_000, 10_000):
        net = plugins.build("categorizer", {"type": "adaptive_network"}, key_path="net", dim=256)
        # exactly J units of sparse, histogram-like centres, voting for 4 categories
        centres = rng.dirichlet(np.full(256, 0.05), size=units)
        weights = np.zeros((4, units))
        weights[np.arange(units) % 4, np.arange(units)] = 0.5
        net.load_state_dict({"dim": 256, "centres": centres, "weights": weights, "n_updates": 0})
        x = rng.dirichlet(np.full(256, 0.05))
        repeats = max(5, args.repeats // (1 + units // 1000))
        network_ms = median_ms(lambda: net.outputs(x), repeats)
        plain_ms = median_ms(lambda: plain_chi_square(x, centres), repeats)
        print(f"  J = {net.n_units:6d} units: {network_ms:8.3f} ms | {plain_ms:8.3f} ms"
              f"  ({net.n_categories} categories)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
