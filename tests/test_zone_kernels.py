"""The compiled zone geometry (``zone_kernels``, ``segment_kernels``) against the shapely formulations it replaces.

On random zones (convex, non-convex, with a hole, either orientation) and the built-in scenarios' zones, thousands of
random points and segments: every kernel gives shapely's answer wherever the input is not degenerate (nothing within
1e-9 of where the answer changes), and distances agree to 1e-12.  Then the degenerate cases the planner builds on
purpose, with the answers of the touching rule: a segment ending on a computed nearest boundary point, along an
edge, through a vertex, and point-like segments.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from geometry_shapes import L_ZONE, U_ZONE, rectangle
from numba import njit
from shapely.geometry import Polygon

import pursuit_env
from baselines import segment_kernels as sk
from baselines import zone_kernels as zk
from baselines.free_space import FreeSpace
from baselines.zone_kernels import ZoneTable
from baselines.zone_queries import samples_near, segmentized

FAR = 1e-9  # inputs closer than this to a change of answer are degenerate and left to the constructed cases
CLEARANCE = 0.16  # the planner's default clearance, about 1.05 r_min sqrt(1 + eps)
DONUT = Polygon(
    [(-2.2, -1.6), (-0.3, -1.6), (-0.3, 0.9), (-2.2, 0.9)], holes=[[(-1.7, -1.0), (-0.8, -1.0), (-0.8, 0.3), (-1.7, 0.3)]]
)


def star(rng: np.random.Generator, center, r_lo: float, r_hi: float, n: int, clockwise: bool = False) -> np.ndarray:
    """A star-shaped ring: ``n`` jittered angles, radii in ``[r_lo, r_hi]`` (gaps below 60 degrees for n >= 8)."""
    angles = 2 * np.pi * (np.arange(n) + rng.uniform(-0.3, 0.3, n)) / n
    radii = rng.uniform(r_lo, r_hi, n)
    ring = np.asarray(center) + radii[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return ring[::-1] if clockwise else ring


def random_zones(seed: int) -> list[Polygon]:
    """Three disjoint zones: a convex hull, a non-convex star and a star with a star-shaped hole."""
    rng = np.random.default_rng(seed)
    convex = shapely.convex_hull(shapely.multipoints(rng.uniform([-3, -3], [-1, -1], (12, 2))))
    concave = Polygon(star(rng, (2.0, -2.0), 0.4, 1.4, 11, clockwise=bool(seed % 2)))
    holed = Polygon(star(rng, (0.0, 2.0), 1.0, 1.5, 13), holes=[star(rng, (0.0, 2.0), 0.3, 0.8, 9, clockwise=seed % 3 == 0)])
    zones = [convex, concave, holed]
    assert all(z.is_valid for z in zones) and shapely.union_all(zones).area == pytest.approx(sum(z.area for z in zones))
    return zones


ZONE_SETS = {
    "U+L": [U_ZONE, L_ZONE],
    "donut+L": [DONUT, L_ZONE],
    **{f"random{s}": random_zones(s) for s in range(3)},
    **{f"scenario:{n}": list(pursuit_env.load_scenario(n).polygons) for n in pursuit_env.scenario_names()},
}
ZONE_SETS = {name: zones for name, zones in ZONE_SETS.items() if zones}  # "open" has none: tested on its own


def box(zones: list[Polygon]) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.array(shapely.union_all(zones).bounds).reshape(2, 2)
    return lo - 0.5, hi + 0.5


def cloud(zones, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` random segments over the zones' box, a fifth of them short, some point-like."""
    rng = np.random.default_rng(seed)
    lo, hi = box(zones)
    a = rng.uniform(lo, hi, (n, 2))
    b = rng.uniform(lo, hi, (n, 2))
    short = rng.random(n) < 0.2
    b[short] = a[short] + rng.normal(0.0, 0.1, (short.sum(), 2))
    b[::50] = a[::50]
    return a, b


def lines(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Shapely's view of each segment: a LineString, or its start Point when point-like (as the planner asks)."""
    point_like = np.linalg.norm(a - b, axis=1) <= zk.POINT_LIKE
    out = np.empty(len(a), dtype=object)
    out[~point_like] = shapely.linestrings(np.stack([a[~point_like], b[~point_like]], axis=1))
    out[point_like] = shapely.points(a[point_like])
    return out


def vertices(zones) -> shapely.Geometry:
    return shapely.multipoints(np.concatenate([shapely.get_coordinates(z) for z in zones]))


def degenerate(zones, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Segments within ``FAR`` of a vertex, or with an end within ``FAR`` of a boundary."""
    boundary = shapely.union_all([z.boundary for z in zones])
    near_vertex = shapely.distance(vertices(zones), lines(a, b)) <= FAR
    near_end = (shapely.distance(boundary, shapely.points(a)) <= FAR) | (shapely.distance(boundary, shapely.points(b)) <= FAR)
    return near_vertex | near_end


# ---------------------------------------------------------------------------------------------------------------
# shapely's formulations (what FreeSpace and zone_queries computed before the kernels)
# ---------------------------------------------------------------------------------------------------------------


def ref_holder(zones, p: np.ndarray) -> np.ndarray:
    out = np.full(len(p), -1)
    for k in reversed(range(len(zones))):
        out[shapely.intersects_xy(zones[k], p[:, 0], p[:, 1])] = k
    return out


def ref_visible(zones, a, b) -> np.ndarray:
    geoms = lines(a, b)
    blocked = np.zeros(len(a), dtype=bool)
    point_like = shapely.get_type_id(geoms) == 0
    for zone in zones:
        meets = shapely.intersects(zone, geoms) & ~shapely.touches(zone, geoms)
        blocked |= np.where(point_like, shapely.contains(zone, geoms), meets)
    return ~blocked


def ref_first_obstacle(zones, a, b) -> int:
    seg, start = shapely.linestrings(np.array([a, b])), shapely.points(a)
    best, best_d = 0, math.inf
    for k, zone in enumerate(zones):
        if zone.intersects(seg) and not zone.touches(seg):
            d = start.distance(zone.intersection(seg))
            if d < best_d:
                best, best_d = k, d
    return best


def ref_samples(zones, sampled, center, radius) -> np.ndarray:
    out = []
    at = shapely.points(center)
    for zone, pts in zip(zones, sampled, strict=True):
        if shapely.distance(zone, at) > radius:
            continue
        out.append(pts[np.einsum("ij,ij->i", pts - center, pts - center) <= radius**2])
        nearest = shapely.get_coordinates(shapely.shortest_line(at, zone.boundary))[1]
        if np.linalg.norm(nearest - center) <= radius:
            out.append(nearest[None, :])
    return np.concatenate(out) if out else np.zeros((0, 2))


# ---------------------------------------------------------------------------------------------------------------
# agreement with shapely on random inputs
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(ZONE_SETS))
def test_point_queries_agree_with_shapely(name):
    zones = ZONE_SETS[name]
    t = ZoneTable.from_polygons(zones)
    p = cloud(zones, 3000, seed=1)[0]
    holder = np.array([zk.holder(x, y, t.edges, t.zone_start) for x, y in p])
    distance = np.array([zk.distance(x, y, t.edges, t.zone_start) for x, y in p])
    boundary = shapely.distance(shapely.union_all([z.boundary for z in zones]), shapely.points(p))
    plain = boundary > FAR
    np.testing.assert_array_equal(holder[plain], ref_holder(zones, p)[plain])
    assert (holder >= 0).sum() > 100 and (holder < 0).sum() > 100
    np.testing.assert_allclose(distance, shapely.distance(shapely.union_all(zones), shapely.points(p)), rtol=0, atol=1e-12)
    for k, zone in enumerate(zones):
        got = np.array([zk.nearest_boundary_point(k, x, y, t.edges, t.zone_start) for x, y in p])
        want = shapely.get_coordinates(shapely.shortest_line(shapely.points(p), zone.boundary))[1::2]
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        own = np.array([zk.zone_distance(x, y, k, t.edges, t.zone_start) for x, y in p])
        np.testing.assert_allclose(own, shapely.distance(zone, shapely.points(p)), rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", sorted(ZONE_SETS))
def test_segment_queries_agree_with_shapely(name):
    zones = ZONE_SETS[name]
    t = ZoneTable.from_polygons(zones)
    a, b = cloud(zones, 3000, seed=2)
    geoms = lines(a, b)
    plain = ~degenerate(zones, a, b)
    visible = np.zeros(len(a), dtype=bool)
    sk.visible_many(a, b, t.edges, t.zone_start, visible)
    np.testing.assert_array_equal(visible[plain], ref_visible(zones, a, b)[plain])
    assert visible.sum() > 300 and (~visible).sum() > 300
    dist = np.stack([shapely.distance(zone, geoms) for zone in zones], axis=1)  # (n, Z)
    pairs = zip(a, b, strict=True)
    ours = np.array([[sk.segment_distance(*p, *q, k, t.edges, t.zone_start) for k in range(len(zones))] for p, q in pairs])
    np.testing.assert_allclose(ours, dist, rtol=0, atol=1e-12)
    clear = np.zeros(len(a), dtype=bool)
    sk.clear_many(a, b, CLEARANCE, t.edges, t.zone_start, clear)
    decided = np.abs(dist.min(axis=1) - CLEARANCE) > FAR
    np.testing.assert_array_equal(clear[decided], ~shapely.dwithin(shapely.union_all(zones), geoms, CLEARANCE)[decided])
    assert clear.sum() > 100 and (~clear).sum() > 100


@pytest.mark.parametrize("name", sorted(ZONE_SETS))
def test_too_close_and_first_obstacle_agree_with_shapely(name):
    zones = ZONE_SETS[name]
    t = ZoneTable.from_polygons(zones)
    a, b = cloud(zones, 1500, seed=3)
    geoms = lines(a, b)
    dist = np.stack([shapely.distance(zone, geoms) for zone in zones], axis=1)
    ordered = np.sort(dist, axis=1)
    unique = (ordered[:, 1] - ordered[:, 0] > FAR) if len(zones) > 1 else np.ones(len(a), dtype=bool)
    plain = ~degenerate(zones, a, b)
    counts = {"near": 0, "meets": 0, "obstacle": 0}
    for i in np.flatnonzero(unique & plain & (np.abs(ordered[:, 0] - CLEARANCE) > FAR)):
        k, x, y = sk.too_close(*a[i], *b[i], CLEARANCE, t.edges, t.zone_start)
        want = int(np.argmin(dist[i]))
        if dist[i, want] >= CLEARANCE:
            assert k == -1, i
            continue
        assert k == want, i
        x_z = shapely.get_coordinates(shapely.shortest_line(zones[want], geoms[i]))[0]
        np.testing.assert_allclose([x, y], x_z, rtol=0, atol=1e-12)
        counts["near"] += 1
        counts["meets"] += dist[i, want] == 0
    proper = plain & (np.linalg.norm(a - b, axis=1) > zk.POINT_LIKE)
    for i in np.flatnonzero(proper):
        want = ref_first_obstacle(zones, a[i], b[i])
        got = sk.first_obstacle(*a[i], *b[i], t.edges, t.zone_start)
        if got != want:  # only a tie in entry distance (two zones entered within FAR) may differ
            entries = [shapely.points(a[i]).distance(zones[k].intersection(geoms[i])) for k in (got, want)]
            assert abs(entries[0] - entries[1]) <= FAR, i
        counts["obstacle"] += want > 0
    assert counts["near"] > 100 and counts["meets"] > 30 and (len(zones) == 1 or counts["obstacle"] > 30), counts


@pytest.mark.parametrize("name", sorted(ZONE_SETS))
def test_samples_near_agree_with_shapely(name):
    zones = ZONE_SETS[name]
    t = ZoneTable.from_polygons(zones)
    sampled = [segmentized(z, 0.05) for z in zones]
    samples, start = zk.sample_table(sampled)
    out = np.empty((len(samples) + len(zones), 2))
    centres = cloud(zones, 300, seed=4)[0]
    for c in centres:
        radius = 1.0247
        n = zk.samples_near(c[0], c[1], radius, samples, start, t.edges, t.zone_start, out)
        want = ref_samples(zones, sampled, c, radius)
        assert n == len(want)
        np.testing.assert_allclose(out[:n], want, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(samples_near(zones, sampled, c, radius), out[:n])


def test_free_space_answers_are_the_kernels():
    zones = [DONUT, L_ZONE]
    space = FreeSpace(zones, CLEARANCE, 0.05, 1.0)
    t = space.table
    a, b = cloud(zones, 200, seed=5)
    for p, q in zip(a, b, strict=True):
        assert space.holder(p) == (None if zk.holder(*p, t.edges, t.zone_start) < 0 else zk.holder(*p, t.edges, t.zone_start))
        assert space.visible(p, q) == sk.visible(*p, *q, t.edges, t.zone_start)
        assert space.first_obstacle(p, q) == sk.first_obstacle(*p, *q, t.edges, t.zone_start)
        found = space.too_close(p, q)
        k, x, y = sk.too_close(*p, *q, CLEARANCE, t.edges, t.zone_start)
        assert (found is None and k == -1) or (found[0] == k and np.array_equal(found[1], [x, y]))
    np.testing.assert_array_equal(space.clear(a[0], b), [sk.clear(*a[0], *q, CLEARANCE, t.edges, t.zone_start) for q in b])


def test_no_zones():
    t = ZoneTable.from_polygons([])
    assert len(t) == 0 and t.edges.shape == (0, 6)
    assert zk.holder(0.0, 0.0, t.edges, t.zone_start) == -1
    assert zk.distance(0.0, 0.0, t.edges, t.zone_start) == math.inf
    assert sk.visible(0.0, 0.0, 1.0, 1.0, t.edges, t.zone_start)
    assert sk.clear(0.0, 0.0, 1.0, 1.0, CLEARANCE, t.edges, t.zone_start)
    assert sk.too_close(0.0, 0.0, 1.0, 1.0, CLEARANCE, t.edges, t.zone_start)[0] == -1
    assert sk.first_obstacle(0.0, 0.0, 1.0, 1.0, t.edges, t.zone_start) == 0
    no_samples = np.zeros((0, 2)), np.zeros(1, dtype=np.int64)
    assert zk.samples_near(0.0, 0.0, 1.0, *no_samples, t.edges, t.zone_start, np.zeros((0, 2))) == 0


# ---------------------------------------------------------------------------------------------------------------
# the table
# ---------------------------------------------------------------------------------------------------------------


def test_table_layout_and_exact_vertices():
    hole = [(0.2, 0.15), (0.3, 0.15), (0.3, 0.25)]
    zone = Polygon([(0.1, 0.1), (0.7, 0.1), (0.7, 0.1), (0.7, 0.3), (0.1, 0.3)], holes=[hole])
    t = ZoneTable.from_polygons([zone, L_ZONE])
    assert t.zone_start.tolist() == [0, 7, 13]  # the repeated vertex makes no edge
    e = t.edges
    np.testing.assert_array_equal(e[:, 4:], e[:, 2:4] / np.sum(e[:, 2:4] ** 2, axis=1)[:, None])
    # a point in the Voronoi region of each vertex gets that vertex, exactly (closing vertices of rings included)
    exact = 0
    for k, poly in enumerate([zone, L_ZONE]):
        for ring in (poly.exterior, *poly.interiors):
            coords = np.asarray(shapely.remove_repeated_points(ring).coords)[:-1]
            for v, prev, nxt in zip(coords, np.roll(coords, 1, axis=0), np.roll(coords, -1, axis=0), strict=True):
                away = (v - prev) / np.linalg.norm(v - prev) + (v - nxt) / np.linalg.norm(v - nxt)
                x = v + 1e-3 * away / np.linalg.norm(away)
                if abs(poly.boundary.distance(shapely.Point(x)) - np.linalg.norm(x - v)) > 1e-15:
                    continue  # another part of the boundary is nearer
                assert zk.nearest_boundary_point(k, *x, t.edges, t.zone_start) == tuple(v)
                exact += 1
    assert exact >= 10


def test_kernels_are_callable_from_compiled_code():
    @njit
    def both(x, y, edges, zone_start):
        return zk.holder(x, y, edges, zone_start), sk.visible(x, y, x + 3.0, y, edges, zone_start)

    t = ZoneTable.from_polygons([L_ZONE])
    assert both(0.8, 0.0, t.edges, t.zone_start) == (0, False)
    assert both(0.0, 1.0, t.edges, t.zone_start) == (-1, True)


# ---------------------------------------------------------------------------------------------------------------
# the degenerate cases the planner makes, and the touching rule's answers
# ---------------------------------------------------------------------------------------------------------------


def outward_ends(zones, k: int, n: int, seed: int):
    """``(q, p)``: ``q`` the computed nearest boundary point of zone ``k`` to a point inside it, ``p`` 0.05 m outwards
    from ``q``, kept when the segment from ``p`` to just short of ``q`` is free of every zone."""
    t = ZoneTable.from_polygons(zones)
    rng = np.random.default_rng(seed)
    zone = zones[k]
    x0, y0, x1, y1 = zone.bounds
    inner = rng.uniform([x0, y0], [x1, y1], (4 * n, 2))
    inner = inner[shapely.contains_xy(zone, inner[:, 0], inner[:, 1])]
    out = []
    for x in inner:
        q = np.array(zk.nearest_boundary_point(k, *x, t.edges, t.zone_start))
        u = (q - x) / np.linalg.norm(q - x)
        p = q + 0.05 * u
        if shapely.distance(shapely.union_all(zones), shapely.linestrings([p, q + 1e-6 * u])) > 0:
            out.append((q, p, u))
    return t, out[:n]


@pytest.mark.parametrize("name", ["U+L", "donut+L", "random1", "scenario:urban"])
def test_segments_ending_on_a_computed_boundary_point_are_visible(name):
    zones = ZONE_SETS[name]
    shapely_blocks = 0
    for k in range(len(zones)):
        t, cases = outward_ends(zones, k, 60, seed=k)
        assert len(cases) > 20
        for q, p, u in cases:
            e, s = t.edges, t.zone_start
            assert zk.holder(*q, e, s) == k  # on the boundary: held (closed zones)
            assert sk.visible(*p, *q, e, s) and sk.visible(*q, *p, e, s)
            assert sk.visible(*q, *q, e, s)  # point-like on the boundary
            for side in (-1e-14, 1e-14):  # ends a few ulps inside or outside: still touching
                assert sk.visible(*p, *(q + side * u), e, s)
            assert not sk.visible(*p, *(q - 1e-6 * u), e, s)  # a micrometre inside: blocked
            assert sk.first_obstacle(*p, *q, e, s) == 0
            assert sk.too_close(*p, *q, CLEARANCE, e, s)[0] == k
            np.testing.assert_allclose(sk.too_close(*p, *q, CLEARANCE, e, s)[1:], q, rtol=0, atol=1e-12)
            assert sk.segment_distance(*p, *q, k, e, s) <= 1e-15
            line = shapely.linestrings([p, q])
            shapely_blocks += zones[k].intersects(line) and not zones[k].touches(line)
    if name.startswith("random"):  # oblique edges: exact predicates put many computed points strictly inside
        assert shapely_blocks > 10


@pytest.mark.parametrize("name", ["U+L", "donut+L", "random0", "random2"])
def test_segments_along_edges_are_visible(name):
    zones = ZONE_SETS[name]
    t = ZoneTable.from_polygons(zones)
    e, s = t.edges, t.zone_start
    for row in e:
        a, v = row[:2], row[:2] + row[2:4]
        n = np.array([row[3], -row[2]]) / np.hypot(row[2], row[3])
        assert sk.visible(*a, *v, e, s)  # the whole edge
        assert sk.visible(*(a + 0.2 * row[2:4]), *(a + 0.7 * row[2:4]), e, s)  # a computed part of it
        for side in (n, -n):  # a micrometre off the edge: one side is free, the other inside
            off = [a + 0.2 * row[2:4] + 1e-6 * side, a + 0.7 * row[2:4] + 1e-6 * side]
            want = ref_visible(zones, off[0][None], off[1][None])[0]
            assert sk.visible(*off[0], *off[1], e, s) == want
    assert sk.visible(*e[0, :2], *e[0, :2], e, s)  # point-like on a vertex


def convex_and_reflex(zones):
    """``(v, w, convex)`` for each vertex ``v`` of each exterior ring: ``w`` a unit direction from ``v`` into the
    exterior (along the bisector of the edges), and whether the interior angle is below 180 degrees."""
    for zone in zones:
        coords = np.asarray(zone.exterior.coords)[:-1]
        for v, prev, nxt in zip(coords, np.roll(coords, 1, axis=0), np.roll(coords, -1, axis=0), strict=True):
            u_in, u_out = (prev - v) / np.linalg.norm(prev - v), (nxt - v) / np.linalg.norm(nxt - v)
            w = -(u_in + u_out) / np.linalg.norm(u_in + u_out)
            convex = not zone.contains(shapely.Point(v + 1e-4 * w))
            yield v, (w if convex else -w), convex


@pytest.mark.parametrize("name", ["U+L", "random0", "random1", "scenario:two_zones"])
def test_segments_through_and_to_vertices(name):
    zones = ZONE_SETS[name]
    t = ZoneTable.from_polygons(zones)
    e, s = t.edges, t.zone_start
    union = shapely.union_all(zones)
    n_convex = 0
    for v, w, convex in convex_and_reflex(zones):
        p = v + 0.03 * w
        if union.distance(shapely.linestrings([p, v + 1e-6 * w])) == 0:
            continue  # another part of a zone is in the way
        assert sk.visible(*p, *v, e, s)  # ends on the vertex from outside, convex or reflex
        assert not sk.visible(*p, *(v - 0.01 * w), e, s)  # on through it into the zone
        if convex:  # a line through the vertex that supports the zone there (perpendicular to the bisector)
            tangent = np.array([-w[1], w[0]])
            ends = v - 0.02 * tangent, v + 0.02 * tangent
            if union.distance(shapely.linestrings([ends[0] + 1e-7 * w, ends[1] + 1e-7 * w])) > 0:
                assert sk.visible(*ends[0], *ends[1], e, s)
                assert not sk.visible(*(ends[0] - 1e-6 * w), *(ends[1] - 1e-6 * w), e, s)  # clips the corner
                assert sk.first_obstacle(*ends[0], *ends[1], e, s) == 0
                n_convex += 1
    assert n_convex > 3


def test_point_like_segments():
    t = ZoneTable.from_polygons([L_ZONE, DONUT])
    e, s = t.edges, t.zone_start
    inside, hole, free = np.array([0.8, 0.0]), np.array([-1.2, -0.3]), np.array([0.0, 1.5])
    for p, want in ((inside, False), (hole, True), (free, True)):
        assert sk.visible(*p, *p, e, s) is want
        assert sk.visible(*p, *(p + 1e-13), e, s) is want
    for x in (0.6 - 1e-14, 0.6, 0.6 + 1e-14):  # on the L's left edge, a few ulps either side
        assert sk.visible(x, 0.3, x, 0.3, e, s)
        assert zk.holder(x, 0.3, e, s) == 0
    assert zk.holder(0.6 - 1e-9, 0.3, e, s) == -1
    assert zk.holder(*hole, e, s) == -1 and zk.distance(*hole, e, s) == pytest.approx(0.4, abs=1e-12)
    # the free point is 0.67 m from the donut's corner (-0.3, 0.9)
    assert not sk.clear(*free, *free, 0.7, e, s) and sk.clear(*free, *free, 0.5, e, s)


def test_grazing_a_zone_then_crossing_another():
    near, far = rectangle(0.0, 0.0, 1.0, 1.0), rectangle(2.0, -1.0, 3.0, 2.0)
    t = ZoneTable.from_polygons([near, far])
    e, s = t.edges, t.zone_start
    p, q = np.array([-1.0, 1.0]), np.array([2.5, 1.0])  # along the near zone's top edge, into the far zone
    assert sk.blocks(*p, *q, 1, e, s) and not sk.blocks(*p, *q, 0, e, s)
    assert sk.first_obstacle(*p, *q, e, s) == 1
    assert sk.too_close(*p, *q, CLEARANCE, e, s)[0] == 0  # both at distance 0: the first zone
    assert sk.first_obstacle(*q, *p, e, s) == 1
