"""``greedy``: straight at the last known evader position with a saturated linear feedback.

A cheap opponent for training smoke tests, not safe by construction: it only bends its desired velocity away
from a zone once it is within ``margin`` of it (a projection that removes the component toward the nearest
boundary point and adds a push outward), so fast approaches can still clip a corner.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pursuit_env.checks import number
from pursuit_env.team import TeamSpec

from .common import acceleration_to_inputs, inputs_to_action, read_team


class GreedyPursuers:
    """Every pursuer flies at the last known evader position.

    ``v_des = sat(k_p (e - p), v_max)`` (projected away from zones within ``margin``), ``a = k_v (v_des - v)``
    saturated to what the tilt limit gives, altitude held by a PD loop; then eq. (6) inverted to inputs.

    :param spec: the team's ``TeamSpec`` (or what ``TeamSpec.of`` takes); only the scenario, names and observation
        layout are used.
    :param gain: k_p in 1/s.
    :param max_speed: v_max in m/s.
    :param velocity_gain: k_v in 1/s.
    :param margin: distance to a zone (m) below which the projection acts.
    """

    name = "greedy"

    def __init__(self, spec: Any, gain: float = 1.2, max_speed: float = 0.8, velocity_gain: float = 2.5, margin: float = 0.3):
        gain, max_speed, velocity_gain, margin = (
            number(arg, value, low=0.0, low_open=True)
            for arg, value in (("gain", gain), ("max_speed", max_speed), ("velocity_gain", velocity_gain), ("margin", margin))
        )
        self.spec = TeamSpec.of(spec)
        self.scenario = self.spec.scenario
        self.names = list(self.spec.names)
        self.altitudes = self.scenario.altitudes
        self.gain, self.max_speed, self.velocity_gain, self.margin = gain, max_speed, velocity_gain, margin
        self.max_acceleration = self.scenario.g * np.tan(self.scenario.max_tilt)
        self.reset()

    def reset(self) -> None:
        self.diagnostics: dict[str, Any] = {}
        self.fallback_count = 0

    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        team = read_team(self.spec, observations)
        fields = team.fields
        p, v = team.states[:, :2], team.states[:, 3:5]
        v_des = _saturate(self.gain * (team.evader - p), self.max_speed)

        distance = fields["zone_distance"][:, 0]
        toward = fields["zone_vector"]
        norm = np.linalg.norm(toward, axis=1, keepdims=True)
        n = np.divide(toward, norm, out=np.zeros_like(toward), where=norm > 1e-9)
        near = (distance < self.margin)[:, None]
        inward = np.maximum(np.einsum("ij,ij->i", v_des, n), 0.0)[:, None]
        push = (self.margin - np.clip(distance, None, self.margin))[:, None] * self.max_speed / self.margin
        v_des = np.where(near, v_des - inward * n - push * n, v_des)

        a_xy = _saturate(self.velocity_gain * (v_des - v), self.max_acceleration)
        a_z = 4.0 * (self.altitudes - team.states[:, 2]) - 3.0 * team.states[:, 5]
        u = acceleration_to_inputs(np.column_stack([a_xy, a_z]), self.scenario)
        actions = inputs_to_action(u, self.scenario)
        self.diagnostics = {"targets": np.repeat(team.evader[None], len(self.names), axis=0), "fallbacks": 0}
        return {a: actions[i] for i, a in enumerate(self.names)}


def _saturate(vectors: np.ndarray, limit: float) -> np.ndarray:
    """Scale rows of ``vectors`` down to norm ``limit``."""
    norm = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return vectors * np.minimum(1.0, limit / np.maximum(norm, 1e-12))
