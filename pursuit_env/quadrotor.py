"""The nonlinear quadrotor plant (``dynamics="nonlinear"``): a true plant outside the controller's linear model.

State per pursuer: the observed ``[x, y, z, vx, vy, vz]`` and, kept inside the simulation (no observation shows
them), the attitude ``[roll, pitch]`` and the wind gust ``[gx, gy, gz]``.  Input: the same ``[dU, roll_d,
pitch_d]`` as eq. (6).  Yaw is held at zero (the paper sets the desired yaw to zero).

* Inner attitude loop: roll and pitch follow their commands with a first-order lag of time constant
  ``attitude_lag`` (``tau``), integrated exactly over the step: ``a(t) = a_d + (a_0 - a_d) exp(-t / tau)``.
* Full rotation, no small angles: the thrust ``U = clip(U* + dU, 0, thrust_to_weight U*)`` acts along the body axis
  of the rotation ``R = R_y(pitch) R_x(roll)`` (yaw 0), so with ``f = g U / U*`` the acceleration is
  ``[-f cos(roll) sin(pitch), f sin(roll), g - f cos(roll) cos(pitch)]``.  These are eq. (6)'s sign conventions:
  positive roll accelerates along +y, positive pitch along -x, positive thrust deviation along -z (the vertical
  axis of eq. (6) points along gravity; only deviations from the hover altitude matter, there is no floor).
* Linear drag on the velocity relative to the air: ``-drag (v - wind)``.
* Wind: ``wind = wind_mean + gust``, each gust component an Ornstein-Uhlenbeck process of stationary standard
  deviation ``wind_gust`` and correlation time ``wind_gust_time``, per pursuer, sampled exactly at the steps:
  ``gust(k + 1) = c gust(k) + wind_gust sqrt(1 - c^2) xi(k)``, ``c = exp(-T_s / wind_gust_time)``, ``xi`` standard
  normal; at reset the gust is drawn from its stationary law.
* Discretisation: eq. (6)'s, ``p(k + 1) = p + T_s v``, ``v(k + 1) = v + T_s a``, with the acceleration at the
  step's mean attitude (the mean of the lag's exact path), the thrust and the wind of the step.

Speed bound (``speed_bound``: the observations' velocity bound on this plant, see ``observations.Bounds``): the
command part of each acceleration component is at most ``a = max(f_hi sin(max_tilt), f_hi - g, g - f_lo
cos(max_tilt)^2)``, with ``f_hi`` and ``f_lo`` the largest and smallest thrust times ``g / U*``, and the drag pulls
the velocity towards the air's.  So with ``0 < drag T_s <= 1`` (the scenario checks it) a velocity component that
starts at rest stays within ``w + (a + disturbance / T_s) / drag`` while the air's velocity, averaged with the
weights of the drag's memory, stays within ``w``.  We take ``w = max |wind_mean| + 6 wind_gust``: that average is
normal with a standard deviation of at most ``wind_gust``, so it lies beyond ``w`` with probability below ``2e-9``
per component and step.  Without drag the air does not act and there is no top speed; the bound is then of the
linear plant's kind, the speed reached from rest at the largest acceleration across the arena's diagonal.

So with no lag, no drag, no wind and small angles the plant linearises to eq. (6) exactly at hover
(``tests/test_quadrotor.py`` checks it); each effect above is model error the controller's linear model does not
have.  The step runs compiled over every world (``kernels.quadrotor_dynamics``).  Random numbers: only the gusts
draw, from the world's generator, ``n x 3`` standard normals at reset and at every step, in the order the simulation
documents, so a world's episode depends only on its seed and its actions.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels
from .scenario import Scenario


#: The gust's standard deviations in the air speed the velocity bound allows for (``speed_bound``).
GUST_SIGMAS = 6.0


def speed_bound(scenario: Scenario) -> float:
    """A bound (m/s) on every velocity component of the nonlinear pursuers of ``scenario``: their top speed against
    the drag in the strongest air the wind model gives (module docstring), or, without drag, the linear plant's kind
    of bound for the largest acceleration."""
    s = scenario
    strongest = min(s.hover_thrust + s.max_thrust_deviation, s.thrust_to_weight * s.hover_thrust)
    f_hi = s.g * strongest / s.hover_thrust
    f_lo = s.g * (s.hover_thrust - s.max_thrust_deviation) / s.hover_thrust
    accel = max(f_hi * math.sin(s.max_tilt), f_hi - s.g, s.g - f_lo * math.cos(s.max_tilt) ** 2)
    if s.drag == 0:
        return math.sqrt(2.0 * s.arena_diagonal * accel)
    air = max(abs(w) for w in s.wind_mean) + GUST_SIGMAS * s.wind_gust
    return air + (accel + s.disturbance / s.dt) / s.drag


class QuadrotorPlant:
    """The nonlinear pursuers of ``n_worlds`` worlds of ``scenario``: their hidden states and their step.

    :ivar attitude: (W, n, 2) each pursuer's ``[roll, pitch]`` (rad).
    :ivar gust: (W, n, 3) each pursuer's wind gust (m/s), the air's velocity minus ``wind_mean``.
    """

    def __init__(self, scenario: Scenario, n_worlds: int) -> None:
        s = scenario
        self.scenario = s
        tau, dt = s.attitude_lag, s.dt
        decay = math.exp(-dt / tau) if tau > 0 else 0.0
        weight = tau / dt * (1.0 - decay) if tau > 0 else 0.0
        top = s.thrust_to_weight * s.hover_thrust
        self.params = np.array([dt, s.g, s.hover_thrust, decay, weight, s.drag, top])
        self.wind_mean = np.array(s.wind_mean, dtype=float)
        self.gust_decay = math.exp(-dt / s.wind_gust_time)
        self.gust_scale = s.wind_gust * math.sqrt(1.0 - self.gust_decay**2)
        shape = (n_worlds, s.n_pursuers)
        self.attitude = np.zeros((*shape, 2))
        self.gust = np.zeros((*shape, 3))

    def reset_world(self, w: int, rng: np.random.Generator) -> None:
        """Level attitude; a gust drawn from its stationary law (``n x 3`` normals, only with ``wind_gust > 0``)."""
        self.attitude[w] = 0.0
        self.gust[w] = 0.0
        if self.scenario.wind_gust > 0:
            self.gust[w] = self.scenario.wind_gust * rng.standard_normal((self.scenario.n_pursuers, 3))

    def step(self, state: np.ndarray, actions: np.ndarray, input_scale: np.ndarray, rngs: list) -> np.ndarray:
        """The next ``state`` (W, n, 6) under ``actions`` (W, n, 3); advances the attitudes and, drawing ``n x 3``
        normals from each world's generator in ``rngs`` (only with ``wind_gust > 0``), the gusts."""
        x_next = np.empty_like(state)
        attitude_next = np.empty_like(self.attitude)
        wind = self.wind_mean + self.gust
        kernels.quadrotor_dynamics(state, self.attitude, wind, actions, input_scale, self.params, x_next, attitude_next)
        self.attitude = attitude_next
        if self.scenario.wind_gust > 0:
            n = self.scenario.n_pursuers
            for w, rng in enumerate(rngs):
                self.gust[w] = self.gust_decay * self.gust[w] + self.gust_scale * rng.standard_normal((n, 3))
        return x_next

    def wind(self, w: int) -> np.ndarray:
        """World ``w``'s air velocity at each pursuer for the next step, shape (n, 3)."""
        return self.wind_mean + self.gust[w]
