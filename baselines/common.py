"""What every pursuer controller shares: reading the pursuers' observations and turning inputs into actions.

Controllers are built from a :class:`~pursuit_env.team.TeamSpec` (the map, limits, names, observation layout and
the nominal model with its uncertainty set) and read nothing else but the pursuers' observations (own states, the
evader when visible, the entry point and the time since it was seen while it hides).
"""

from __future__ import annotations

from dataclasses import dataclass
import numpy as np
import scipy.linalg as sla

from pursuit_env.scenario import Scenario
from pursuit_env.team import TeamSpec
from pursuit_env.team import input_limits as input_limits


@dataclass(frozen=True)
class TeamKnowledge:
    """The pursuers' shared picture at one step (parsed from their observations).

    :ivar states: (n, 6) own states ``[x, y, z, vx, vy, vz]``.
    :ivar evader: (2,) last known evader position (the current one while visible, the entry point while hidden).
    :ivar visible: whether the evader is seen this step.
    :ivar time_since_seen: ``t - tau`` in seconds.
    :ivar fields: every pursuer's observation split into its named fields, arrays of shape (n, size).
    """

    states: np.ndarray
    evader: np.ndarray
    visible: bool
    time_since_seen: float
    fields: dict[str, np.ndarray]


def read_team(spec: TeamSpec, observations: dict[str, np.ndarray]) -> TeamKnowledge:
    """Parse the pursuers' observations (all pursuers must be present)."""
    missing = [a for a in spec.names if a not in observations]
    if missing:
        raise ValueError(f"observations must hold every pursuer; missing {missing}")
    fields = spec.layout.split(np.stack([np.asarray(observations[a], dtype=float) for a in spec.names]))
    states = fields["own_state"]
    evader = fields["evader_relative"][0] + states[0, :2]
    return TeamKnowledge(
        states=states,
        evader=evader,
        visible=bool(fields["evader_visible"][0, 0] > 0.5),
        time_since_seen=float(fields["time_since_seen"][0, 0]),
        fields=fields,
    )


def inputs_to_action(u: np.ndarray, scenario: Scenario) -> np.ndarray:
    """Inputs ``[dU, phi, theta]`` (..., 3) to env actions in [-1, 1] (clipped), float32."""
    return np.clip(np.asarray(u, dtype=float) / input_limits(scenario), -1.0, 1.0).astype(np.float32)


def acceleration_to_inputs(acceleration: np.ndarray, scenario: Scenario) -> np.ndarray:
    """Invert eq. (6): the inputs that give ``acceleration`` (..., 3) in m/s^2 on the nominal model
    (``ax = -g theta``, ``ay = g phi``, ``az = -g dU / U*``)."""
    a = np.asarray(acceleration, dtype=float)
    g, hover = scenario.g, scenario.hover_thrust
    return np.stack([-a[..., 2] * hover / g, a[..., 1] / g, -a[..., 0] / g], axis=-1)


def discrete_lqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(K, P)``: the LQR gain of ``u = K x`` (sign included) and the Riccati solution (scipy's DARE)."""
    P = sla.solve_discrete_are(A, B, Q, R)
    BtP = B.T @ P
    return -np.linalg.solve(R + BtP @ B, BtP @ A), P
