"""Asymmetric, non-convex test zones in a non-square arena (so that x/y mix-ups and convexity shortcuts fail).

Arena: ``[-2.5, 2.5] x [-2, 2]`` metres (the paper's scenario).  ``U_ZONE`` opens upwards with arms of different
heights and widths; ``L_ZONE`` has a long vertical bar and a foot to the right.  Their bounding ellipses overlap, so the
two-zone tests exercise the "E_Z of one zone crosses another zone" cases.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon

ARENA_LO = np.array([-2.5, -2.0])
ARENA_HI = np.array([2.5, 2.0])

# U: outer box x in [-1.9, -0.5], y in [-0.2, 0.8]; pocket x in [-1.6, -0.85], y >= 0.15; left arm top at y = 0.6.
U_ZONE = Polygon(
    [(-1.9, -0.2), (-0.5, -0.2), (-0.5, 0.8), (-0.85, 0.8), (-0.85, 0.15), (-1.6, 0.15), (-1.6, 0.6), (-1.9, 0.6)]
)
# L: bar x in [0.6, 1.05], y in [-1.3, 0.9]; foot x in [1.05, 1.7], y in [-1.3, -0.85].
L_ZONE = Polygon([(0.6, -1.3), (1.7, -1.3), (1.7, -0.85), (1.05, -0.85), (1.05, 0.9), (0.6, 0.9)])
ZONES = [U_ZONE, L_ZONE]


def rectangle(x0: float, y0: float, x1: float, y1: float) -> Polygon:
    """Axis-aligned rectangle ``[x0, x1] x [y0, y1]``."""
    return Polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


# The zones as unions of rectangles, for closed-form integrals.
U_RECTS = [(-1.9, -0.2, -0.5, 0.15), (-1.9, 0.15, -1.6, 0.6), (-0.85, 0.15, -0.5, 0.8)]
L_RECTS = [(0.6, -1.3, 1.05, 0.9), (1.05, -1.3, 1.7, -0.85)]


def random_points_in(region: shapely.Geometry, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniformly distributed in ``region`` (rejection sampling in its bounding box), shape (n, 2)."""
    x0, y0, x1, y1 = region.bounds
    shapely.prepare(region)
    out = np.zeros((0, 2))
    while len(out) < n:
        cand = rng.uniform([x0, y0], [x1, y1], size=(4 * n, 2))
        out = np.vstack([out, cand[shapely.contains_xy(region, cand[:, 0], cand[:, 1])]])
    return out[:n]


def free_points(zones: list[Polygon], n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points of the arena outside every closed zone, shape (n, 2)."""
    union = shapely.union_all(zones)
    out = np.zeros((0, 2))
    while len(out) < n:
        cand = rng.uniform(ARENA_LO, ARENA_HI, size=(4 * n, 2))
        out = np.vstack([out, cand[~shapely.intersects_xy(union, cand[:, 0], cand[:, 1])]])
    return out[:n]
