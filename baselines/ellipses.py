"""Ellipses in the plane, and the paper's bounding ellipse ``E_Z`` of a no-fly zone.

An :class:`Ellipse` is ``{z : (z - center)^T shape (z - center) <= 1}``.  :func:`bounding_ellipse` builds ``E_Z``,
the minimum-area ellipse centred at a zone's centroid that keeps ``r_min`` from the zone; Algorithm 1 navigates
round a zone on it.  Points are numpy arrays in metres, shape (2,) or (n, 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from shapely.geometry import Polygon

from pursuit_env import checks

from .zone_queries import polygons

__all__ = ["Ellipse", "bounding_ellipse", "quad_rows"]


@dataclass(frozen=True)
class Ellipse:
    """The ellipse ``{z : (z - center)^T shape (z - center) <= 1}``.

    :param center: shape (2,).
    :param shape: symmetric positive-definite matrix, shape (2, 2).
    """

    center: np.ndarray
    shape: np.ndarray

    @property
    def area(self) -> float:
        """``pi / sqrt(det shape)``."""
        return float(np.pi / np.sqrt(np.linalg.det(self.shape)))

    @property
    def semi_axes(self) -> np.ndarray:
        """Semi-axis lengths, shape (2,), major first."""
        return np.sort(1.0 / np.sqrt(np.linalg.eigvalsh(self.shape)))[::-1]

    def boundary_points(self, n: int) -> np.ndarray:
        """``n`` points on the ellipse, counter-clockwise, equally spaced in the eccentric angle; shape (n, 2)."""
        values, vectors = np.linalg.eigh(self.shape)
        if np.linalg.det(vectors) < 0:
            vectors = vectors[:, ::-1]
            values = values[::-1]
        t = 2.0 * np.pi * np.arange(checks.integer("n", n, 3)) / n
        local = np.stack([np.cos(t) / np.sqrt(values[0]), np.sin(t) / np.sqrt(values[1])], axis=1)
        return self.center + local @ vectors.T


def quad_rows(d: np.ndarray) -> np.ndarray:
    """Rows ``(dx^2, 2 dx dy, dy^2)`` so that ``d^T Q d = rows @ (Q00, Q01, Q11)``; d of shape (n, 2) -> (n, 3)."""
    return np.stack([d[:, 0] ** 2, 2.0 * d[:, 0] * d[:, 1], d[:, 1] ** 2], axis=1)


def _max_log_det(rows: np.ndarray, *, gap: float = 1e-12) -> np.ndarray:
    """``argmax log det S(a) s.t. rows @ a <= 1`` with ``S(a) = [[a0, a1], [a1, a2]]``: a barrier method.

    Newton's method on ``-t log det S(a) - sum_k log(1 - rows_k . a)`` with a feasible backtracking line search, ``t``
    growing tenfold until the duality gap ``m / t`` is below ``gap``.  Three unknowns, so every step is exact linear
    algebra; this is more accurate than a conic solver's exponential cone (about 1e-5 relative with defaults).

    :param rows: constraint rows, shape (m, 3), such that the problem is bounded (points spanning the plane).
    :returns: ``a``, shape (3,).
    """
    basis = np.array([[[1.0, 0.0], [0.0, 0.0]], [[0.0, 1.0], [1.0, 0.0]], [[0.0, 0.0], [0.0, 1.0]]])
    a = np.array([1.0, 0.0, 1.0]) * 0.5 / float(np.max(rows[:, 0] + rows[:, 2]))  # strictly feasible
    m = len(rows)

    def objective(x: np.ndarray, t: float) -> float:
        slack = 1.0 - rows @ x
        det = x[0] * x[2] - x[1] ** 2
        if np.any(slack <= 0) or det <= 0 or x[0] <= 0:
            return math.inf
        return -t * math.log(det) - float(np.sum(np.log(slack)))

    t = 1.0
    while True:
        for _ in range(100):
            S_inv = np.linalg.inv(np.array([[a[0], a[1]], [a[1], a[2]]]))
            slack = 1.0 - rows @ a
            grad = -t * np.einsum("ij,kji->k", S_inv, basis) + rows.T @ (1.0 / slack)
            SB = np.einsum("ij,kjl->kil", S_inv, basis)
            hess = t * np.einsum("kij,lji->kl", SB, SB) + (rows / slack[:, None] ** 2).T @ rows
            step = -np.linalg.solve(hess, grad)
            decrement = float(-grad @ step)
            if decrement / 2 <= 1e-14:
                break
            size, f0 = 1.0, objective(a, t)
            while objective(a + size * step, t) > f0 - 0.25 * size * decrement and size > 1e-12:
                size *= 0.5
            a = a + size * step
        if m / t < gap:
            return a
        t *= 10.0


def bounding_ellipse(zone: Polygon, r_min: float, *, quad_segs: int = 16) -> Ellipse:
    """``E_Z``: the minimum-area ellipse centred at the zone's centroid that keeps at least ``r_min`` from the zone.

    How the paper's sentence is read: "the minimum-volume ellipsoid around Z that is centered at the centroid of Z
    and is r_min distance from the closest boundary point of Z" is taken as the smallest-area ellipse ``E`` centred at
    the area centroid ``c`` of ``Z`` such that every point of ``E``'s boundary is at least ``r_min`` from ``Z``, i.e.
    ``E`` contains the dilation ``Z ⊕ B(r_min)``; at the optimum the closest point of ``Z`` is at exactly
    ``r_min``.  Since ``E`` is convex this is the same as containing ``conv(Z) ⊕ B(r_min)``.

    That set is replaced by the polygon shapely's buffer makes of ``conv(Z)`` with radius ``r_min / cos(pi / (4
    quad_segs))``, whose edges are tangent to (so contain) the exact arcs; the ellipse is then the solution of
    ``max log det A s.t. (x_k - c)^T A (x_k - c) <= 1`` over that polygon's vertices (solved once per zone by a
    barrier method to a duality gap of 1e-12), rescaled so that no vertex is outside.  The result is conservative by at
    most ``r_min (1 / cos(pi / (4 quad_segs)) - 1)`` (0.12 % of ``r_min`` for the default).

    :param zone: the no-fly zone (Polygon, non-convex allowed).  Its centroid may lie outside it (a U shape).
    :param r_min: required clearance in metres (>= 0; 0 gives the minimum-area ellipse through the hull).
    :param quad_segs: buffer segments per quarter circle (>= 1).
    """
    (zone,) = polygons("zone", [zone])
    r_min = checks.number("r_min", r_min, 0.0)
    segs = checks.integer("quad_segs", quad_segs, 1)
    center = np.array(zone.centroid.coords[0])
    hull = zone.convex_hull
    if r_min > 0:
        hull = hull.buffer(r_min / math.cos(math.pi / (4 * segs)), quad_segs=segs)
    verts = np.asarray(hull.exterior.coords)[:-1] - center
    scale = float(np.max(np.linalg.norm(verts, axis=1)))
    a = _max_log_det(quad_rows(verts / scale))  # in units of the farthest vertex, for conditioning
    shape = np.array([[a[0], a[1]], [a[1], a[2]]]) / scale**2
    worst = float(np.max(quad_rows(verts) @ np.array([shape[0, 0], shape[0, 1], shape[1, 1]])))
    if worst > 1.0:
        shape = shape / worst
    return Ellipse(center=center, shape=shape)
