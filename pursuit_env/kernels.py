"""Compiled kernels of the simulation core (numba, ``nopython``, cached on disk).

Every world count runs through the same kernels: the PettingZoo env (one world) and the batched VecEnvs (many)
share one implementation, which loops over worlds and bodies, so a world's numbers cannot depend on how many were stepped
beside it.  Each kernel spells out its floating-point operations in the order the docstring gives (no fast-math, so
no reassociation or fused multiply-add), which is also the order of the NumPy code it replaced: the results are the
same bits as before.

Why compiled code: the arrays of one world hold two to six numbers, and NumPy's per-call overhead (about a
microsecond) times the ~60 calls of a step was most of the step.  The kernels are shape-generic; the first call in
a process loads the machine code numba cached next to this file or in the user's cache directory (compiling it
once, about 1.5 s, if there is none; every process compiles it where neither is writable).

Edge table (``ZoneMap.edges``, shape (E, 6)): per zone edge ``a + t e``, ``t in [0, 1]``, the columns
``a_x, a_y, e_x, e_y, e_x / |e|^2, e_y / |e|^2``.

Goals (``GoalMap``): ``discs`` (G, 3) holds ``c_x, c_y, r`` of each disc goal, ``bounds`` (G + 1,) the rows of each
polygon goal in the goal edge table ``edges`` (rows ``bounds[g]`` to ``bounds[g + 1] - 1``; none for a disc), whose
columns are the zone table's and then the edge's end ``b_x, b_y`` (shape (E_g, 8)).
"""

from __future__ import annotations

import math

import numpy as np

from .compiled import compiled as _compiled

# ----------------------------------------------------------------------------------------------------------------
# zone geometry
# ----------------------------------------------------------------------------------------------------------------


@_compiled(inline="always")
def _nearest_point(x, y, edges):  # pragma: no cover - compiled
    """``(v_x, v_y, d^2)``: the vector from ``(x, y)`` to the nearest point of any edge, and its squared length.

    Per edge, with ``r = a - (x, y)``: ``t = clip(-(r_x u_x + r_y u_y), 0, 1)``, ``v = (t e_x + r_x, t e_y + r_y)``,
    ``d^2 = v_x v_x + v_y v_y``; the first edge with the smallest ``d^2`` wins."""
    best, bx, by = np.inf, 0.0, 0.0
    for e in range(edges.shape[0]):
        rx = edges[e, 0] - x
        ry = edges[e, 1] - y
        t = rx * edges[e, 4]
        t += ry * edges[e, 5]
        t = min(max(-t, 0.0), 1.0)
        vx = t * edges[e, 2] + rx
        vy = t * edges[e, 3] + ry
        d2 = vx * vx
        d2 += vy * vy
        if d2 < best:
            best, bx, by = d2, vx, vy
    return bx, by, best


@_compiled(inline="always")
def _ray_range(x, y, k, edges, inverse, directions, sensor_range):  # pragma: no cover - compiled
    """Distance from ``(x, y)`` along ``directions[k]`` to the first edge, at most ``sensor_range``.

    Per edge, with ``r = a - (x, y)`` and ``inverse[k, e] = 1 / (d x e)`` (NaN for a parallel edge, so that no
    comparison holds): ``s = (r_x e_y - r_y e_x) inverse`` along the ray, ``t = (r_x d_y - r_y d_x) inverse`` along
    the edge; a hit needs ``s >= 0`` and ``0 <= t <= 1``; the range is the smallest ``s`` of a hit."""
    dx, dy = directions[k, 0], directions[k, 1]
    best = sensor_range
    for e in range(edges.shape[0]):
        rx = edges[e, 0] - x
        ry = edges[e, 1] - y
        s = (rx * edges[e, 3] - ry * edges[e, 2]) * inverse[k, e]
        t = (rx * dy - ry * dx) * inverse[k, e]
        if s >= 0.0 and t >= 0.0 and t <= 1.0 and s < best:
            best = s
    return best


@_compiled(inline="always")
def _signed_distance(d2, inside, sensor_range):  # pragma: no cover - compiled
    """``sqrt(d2)``, negative when ``inside``, clipped to ``[-sensor_range, sensor_range]``."""
    d = math.sqrt(d2)
    if inside:
        d = -d
    return min(max(d, -sensor_range), sensor_range)


@_compiled()
def nearest_boundary(points, inside, edges, sensor_range, vector, distance):  # pragma: no cover - compiled
    """For points (P, 2): the vector to the nearest zone-boundary point into ``vector`` (P, 2) and the signed,
    capped distance into ``distance`` (P,).  No edges: vector 0 and ``d^2 = inf``, so distance ``sensor_range``."""
    for p in range(points.shape[0]):
        vx, vy, d2 = _nearest_point(points[p, 0], points[p, 1], edges)
        vector[p, 0], vector[p, 1] = vx, vy
        distance[p] = _signed_distance(d2, inside[p], sensor_range)


@_compiled()
def ray_ranges(points, edges, inverse, directions, sensor_range, ranges):  # pragma: no cover - compiled
    """Range along each of K directions for points (P, 2) into ``ranges`` (P, K)."""
    for p in range(points.shape[0]):
        for k in range(directions.shape[0]):
            ranges[p, k] = _ray_range(points[p, 0], points[p, 1], k, edges, inverse, directions, sensor_range)


@_compiled(inline="always")
def _in_polygon(x, y, edges, first, last):  # pragma: no cover - compiled
    """Whether ``(x, y)`` lies inside or on the polygon of goal edge rows ``first`` to ``last - 1``.

    On an edge: ``e_x (y - a_y) - e_y (x - a_x)`` is exactly 0 and the point lies in the edge's bounding box (exact
    for axis-parallel edges, such as a strip along a wall).  Inside: the even-odd rule along +x, an edge counting
    when ``a_y > y`` differs from ``b_y > y`` and ``x < a_x + e_x (y - a_y) / e_y``."""
    inside = False
    for e in range(first, last):
        ax, ay, ex, ey, bx, by = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3], edges[e, 6], edges[e, 7]
        cross = ex * (y - ay) - ey * (x - ax)
        if cross == 0.0 and min(ax, bx) <= x <= max(ax, bx) and min(ay, by) <= y <= max(ay, by):
            return True
        if (ay > y) != (by > y) and x < ax + ex * (y - ay) / ey:
            inside = not inside
    return inside


@_compiled(inline="always")
def _in_goal(x, y, g, discs, bounds, edges):  # pragma: no cover - compiled
    """Whether ``(x, y)`` lies inside or on goal ``g``: for a disc ``q_x q_x + q_y q_y <= r r`` with ``q = p - c``,
    for a polygon ``_in_polygon``."""
    if bounds[g] == bounds[g + 1]:
        qx = x - discs[g, 0]
        qy = y - discs[g, 1]
        q2 = qx * qx
        q2 += qy * qy
        return q2 <= discs[g, 2] * discs[g, 2]
    return _in_polygon(x, y, edges, bounds[g], bounds[g + 1])


@_compiled(inline="always")
def _goal_nearest(x, y, g, discs, bounds, edges):  # pragma: no cover - compiled
    """``(v_x, v_y, d)``: the vector from ``(x, y)`` to the nearest point of goal ``g`` and its length, both 0 inside.

    Outside a disc, with ``q = p - c`` and ``s = sqrt(q_x q_x + q_y q_y)``: ``v = -q ((s - r) / s)``, ``d = s - r``;
    outside a polygon: ``_nearest_point`` over its edges, ``d = sqrt(d^2)``."""
    if _in_goal(x, y, g, discs, bounds, edges):
        return 0.0, 0.0, 0.0
    first, last = bounds[g], bounds[g + 1]
    if first == last:
        qx = x - discs[g, 0]
        qy = y - discs[g, 1]
        q2 = qx * qx
        q2 += qy * qy
        s = math.sqrt(q2)
        f = (s - discs[g, 2]) / s
        return -qx * f, -qy * f, s - discs[g, 2]
    vx, vy, d2 = _nearest_point(x, y, edges[first:last])
    return vx, vy, math.sqrt(d2)


@_compiled()
def goal_queries(points, discs, bounds, edges, goal_range, vector, distance, inside):  # pragma: no cover - compiled
    """For points (P, 2) and every goal: the vector to its nearest point into ``vector`` (P, G, 2) and the distance
    into ``distance`` (P, G), both clipped to ``[-goal_range, goal_range]``, and ``inside`` (P, G)."""
    for p in range(points.shape[0]):
        for g in range(discs.shape[0]):
            vx, vy, d = _goal_nearest(points[p, 0], points[p, 1], g, discs, bounds, edges)
            vector[p, g, 0] = min(max(vx, -goal_range), goal_range)
            vector[p, g, 1] = min(max(vy, -goal_range), goal_range)
            distance[p, g] = min(d, goal_range)
            inside[p, g] = _in_goal(points[p, 0], points[p, 1], g, discs, bounds, edges)


# ----------------------------------------------------------------------------------------------------------------
# one step of every world
# ----------------------------------------------------------------------------------------------------------------


@_compiled()
def pursuer_dynamics(A, B, x, actions, input_scale, x_next):  # pragma: no cover - compiled
    """``x_next = A x + B u`` per world and pursuer, ``u = clip(action, -1, 1) * input_scale``.

    Shapes: A (W, n, 6, 6), B (W, n, 6, m), x (W, n, 6), actions (W, n, m), x_next (W, n, 6).  Each row sums
    ``A_ij x_j`` over j in order, then ``B_ij u_j`` over j in order, and adds the two sums."""
    W, n, nx = x.shape
    nu = actions.shape[2]
    u = np.empty(nu)
    for w in range(W):
        for i in range(n):
            for j in range(nu):
                u[j] = min(max(actions[w, i, j], -1.0), 1.0) * input_scale[j]
            for r in range(nx):
                ax = 0.0
                for j in range(nx):
                    ax += A[w, i, r, j] * x[w, i, j]
                bu = 0.0
                for j in range(nu):
                    bu += B[w, i, r, j] * u[j]
                x_next[w, i, r] = ax + bu


@_compiled()
def quadrotor_dynamics(x, attitude, wind, actions, input_scale, params, x_next, attitude_next):  # pragma: no cover
    """One step of the nonlinear quadrotor (``pursuit_env.quadrotor`` states the model) per world and pursuer.

    Shapes: x (W, n, 6), attitude (W, n, 2) ``[roll, pitch]``, wind (W, n, 3) the air's velocity over the step,
    actions (W, n, 3), x_next (W, n, 6), attitude_next (W, n, 2); ``params`` = ``[T_s, g, U*, decay, weight, drag,
    U_max]`` with ``decay = exp(-T_s / tau)`` and ``weight = tau / T_s (1 - decay)`` (both 0 without lag).

    With ``u = clip(action, -1, 1) * input_scale = [dU, roll_d, pitch_d]``: the attitude over the step is the lag's
    mean ``a_d + (a - a_d) weight`` and at its end ``a_d + (a - a_d) decay``; the thrust ``U = clip(U* + dU, 0,
    U_max)``, ``f = g (U / U*)``; the acceleration ``[-f cos(roll) sin(pitch), f sin(roll), g - f cos(roll)
    cos(pitch)] - drag (v - wind)`` at the mean attitude; then ``p + T_s v`` and ``v + T_s a``, as eq. (6)
    discretises."""
    dt, g, hover, decay, weight, drag, top = params[0], params[1], params[2], params[3], params[4], params[5], params[6]
    W, n, _ = x.shape
    for w in range(W):
        for i in range(n):
            thrust = min(max(actions[w, i, 0], -1.0), 1.0) * input_scale[0]
            roll_d = min(max(actions[w, i, 1], -1.0), 1.0) * input_scale[1]
            pitch_d = min(max(actions[w, i, 2], -1.0), 1.0) * input_scale[2]
            roll = roll_d + (attitude[w, i, 0] - roll_d) * weight
            pitch = pitch_d + (attitude[w, i, 1] - pitch_d) * weight
            attitude_next[w, i, 0] = roll_d + (attitude[w, i, 0] - roll_d) * decay
            attitude_next[w, i, 1] = pitch_d + (attitude[w, i, 1] - pitch_d) * decay
            f = g * (min(max(hover + thrust, 0.0), top) / hover)
            cos_roll = math.cos(roll)
            ax = -f * (cos_roll * math.sin(pitch)) - drag * (x[w, i, 3] - wind[w, i, 0])
            ay = f * math.sin(roll) - drag * (x[w, i, 4] - wind[w, i, 1])
            az = g - f * (cos_roll * math.cos(pitch)) - drag * (x[w, i, 5] - wind[w, i, 2])
            for c in range(3):
                x_next[w, i, c] = x[w, i, c] + dt * x[w, i, 3 + c]
            x_next[w, i, 3] = x[w, i, 3] + dt * ax
            x_next[w, i, 4] = x[w, i, 4] + dt * ay
            x_next[w, i, 5] = x[w, i, 5] + dt * az


@_compiled()
def move_evader(position, actions, step_length, arena, moved):  # pragma: no cover - compiled
    """The evader's move per world: the action's norm clipped to 1, times ``step_length``, then clamped to the
    arena ``[xmin, ymin, xmax, ymax]``.  ``a / max(sqrt(a_x a_x + a_y a_y), 1)`` per coordinate."""
    for w in range(position.shape[0]):
        ax, ay = actions[w, 0], actions[w, 1]
        scale = max(math.sqrt(ax * ax + ay * ay), 1.0)
        x = position[w, 0] + step_length * (ax / scale)
        y = position[w, 1] + step_length * (ay / scale)
        moved[w, 0] = min(max(x, arena[0]), arena[2])
        moved[w, 1] = min(max(y, arena[1]), arena[3])


@_compiled()
def step_outcome(
    pursuer_xy, evader, visible, inside, step_count, max_steps, capture_radius, capture_reward, distance_cost,
    zone_penalty, terminate_on_violation, discs, bounds, edges, escape_reward,
    reward, captured, escaped, terminated, truncated, min_distance,
):  # fmt: skip  # pragma: no cover - compiled
    """Per world: the nearest pursuer's horizontal distance (``sqrt`` of the smallest ``dx dx + dy dy``), capture
    (visible and within ``capture_radius``), escape (the evader inside or on a goal, and not captured: capture wins),
    the team reward ``capture_reward [captured] - distance_cost d - zone_penalty (pursuers inside)``, minus
    ``escape_reward`` on an escape, termination (capture, escape, or a violation when ``terminate_on_violation``)
    and truncation (``step_count >= max_steps`` and not terminated)."""
    for w in range(evader.shape[0]):
        nearest = np.inf
        n_inside = 0
        for i in range(pursuer_xy.shape[1]):
            dx = pursuer_xy[w, i, 0] - evader[w, 0]
            dy = pursuer_xy[w, i, 1] - evader[w, 1]
            nearest = min(nearest, dx * dx + dy * dy)
            n_inside += 1 if inside[w, i] else 0
        d = math.sqrt(nearest)
        caught = visible[w] and d <= capture_radius
        min_distance[w] = d
        captured[w] = caught
        reached = False
        for g in range(discs.shape[0]):
            reached = reached or _in_goal(evader[w, 0], evader[w, 1], g, discs, bounds, edges)
        away = reached and not caught
        escaped[w] = away
        r = capture_reward * (1.0 if caught else 0.0) - distance_cost * d - zone_penalty * n_inside
        reward[w] = r - escape_reward if away else r
        terminated[w] = caught or away or (terminate_on_violation and n_inside > 0)
        truncated[w] = step_count[w] >= max_steps and not terminated[w]


# ----------------------------------------------------------------------------------------------------------------
# observations
# ----------------------------------------------------------------------------------------------------------------


@_compiled()
def observe(
    pursuer_state, evader, last_seen, visible, time_since, inside, edges, inverse, directions, sensor_range,
    evader_speed, discs, bounds, goal_edges, goal_range, offsets, pursuer_gather, evader_gather, pursuer_low, pursuer_high,
    evader_low, evader_high, pursuer_obs, evader_obs,
):  # fmt: skip  # pragma: no cover - compiled
    """Every observation of every world.

    Per world it writes one float64 source row (``Simulation._observation_gathers`` lays it out; ``offsets`` holds
    the first index of: state, evader, last seen, visible, time since seen, reach, evader inside, zero, zone
    vectors, zone distances, ranges, goal vectors, goal distances), sensing the n pursuers and the evader
    (``inside`` (W, n + 1)) against the zones and the goals (``goal_queries``' numbers), then each observation entry
    as ``float32(source[a] - source[b])`` for its gather pair ``(a, b)``, clipped to its bounds (``*_low``,
    ``*_high``: the layouts' float32 bounds as float64, so an entry inside them is cast unchanged).
    """
    W, n, _ = pursuer_state.shape
    K = directions.shape[0]
    G = discs.shape[0]
    source = np.empty(offsets[-1])
    o_state, o_evader, o_seen, o_visible, o_time, o_reach, o_inside, o_zero, o_vector, o_distance, o_ranges = offsets[:11]
    o_goal_vector, o_goal_distance = offsets[11], offsets[12]
    for w in range(W):
        for i in range(n):
            for c in range(6):
                source[o_state + 6 * i + c] = pursuer_state[w, i, c]
        source[o_evader], source[o_evader + 1] = evader[w, 0], evader[w, 1]
        source[o_seen], source[o_seen + 1] = last_seen[w, 0], last_seen[w, 1]
        source[o_visible] = 1.0 if visible[w] else 0.0
        source[o_time] = time_since[w]
        source[o_reach] = evader_speed * time_since[w]
        source[o_inside] = 1.0 if inside[w, n] else 0.0
        source[o_zero] = 0.0
        for b in range(n + 1):
            x = pursuer_state[w, b, 0] if b < n else evader[w, 0]
            y = pursuer_state[w, b, 1] if b < n else evader[w, 1]
            vx, vy, d2 = _nearest_point(x, y, edges)  # no zones: (0, 0, inf), so the distance is sensor_range
            source[o_vector + 2 * b], source[o_vector + 2 * b + 1] = vx, vy
            source[o_distance + b] = _signed_distance(d2, inside[w, b], sensor_range)
            for k in range(K):
                source[o_ranges + K * b + k] = _ray_range(x, y, k, edges, inverse, directions, sensor_range)
            for g in range(G):
                gx, gy, gd = _goal_nearest(x, y, g, discs, bounds, goal_edges)
                source[o_goal_vector + 2 * (G * b + g)] = min(max(gx, -goal_range), goal_range)
                source[o_goal_vector + 2 * (G * b + g) + 1] = min(max(gy, -goal_range), goal_range)
                source[o_goal_distance + G * b + g] = min(gd, goal_range)
        for i in range(n):
            for j in range(pursuer_gather.shape[2]):
                value = source[pursuer_gather[0, i, j]] - source[pursuer_gather[1, i, j]]
                pursuer_obs[w, i, j] = np.float32(min(max(value, pursuer_low[j]), pursuer_high[j]))
        for j in range(evader_gather.shape[1]):
            value = source[evader_gather[0, j]] - source[evader_gather[1, j]]
            evader_obs[w, j] = np.float32(min(max(value, evader_low[j]), evader_high[j]))
