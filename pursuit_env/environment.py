"""The PettingZoo API: a thin batch-of-one view over ``simulator.Simulation``."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils import parallel_to_aec

from .actions import check_action
from .evaders import EvaderPolicy, make_evader_policy
from .scenario import Scenario
from .scenarios import load_scenario
from .simulator import Simulation, StepOutcome
from .team import EVADER, TeamSpec


class PursuitEvasionEnv(ParallelEnv):
    """Quadrotor pursuers chase a ground evader that can hide inside no-fly zones.

    ## Description
    The world of the paper *Cooperative Multi-Quadrotor Pursuit of an Evader in an Environment with No-Fly Zones*:
    ``n`` quadrotors, each flying at its own altitude with the linearized translational model
    of eq. (6) and a *true* model drawn from the interval set of eq. (8) (or, with ``dynamics="nonlinear"``, as
    quadrotors outside that model: ``pursuit_env.quadrotor``), chase a ground robot of bounded speed.
    The pursuers must never enter a no-fly zone (a polygon, possibly non-convex); the evader drives through them
    and is hidden while inside.  The world is given by a ``Scenario`` (see ``pursuit_env.scenario``).

    ## Agents
    ``pursuer_0`` ... ``pursuer_{n-1}`` and ``evader_0`` (``pursuit_env.EVADER``).  With ``evader_policy`` the evader
    is driven inside the env by that policy and only the pursuers are agents.

    ## Action Space
    Pursuer: ``Box(-1, 1, (3,), float32)``, scaled to ``[dU, phi_d, theta_d] = a * [max_thrust_deviation,
    max_tilt, max_tilt]`` (thrust deviation in units of the hover thrust U*, roll and pitch in rad; eq. (6) makes
    a positive pitch accelerate along -x, a positive roll along +y, a positive dU along -z).  Evader:
    ``Box(-1, 1, (2,), float32)``, a velocity in units of ``evader_speed`` whose norm is clipped to 1.
    Finite actions outside [-1, 1] are clipped; wrong shapes, NaN or inf raise ``ValueError``.

    ## Observation Space
    Flat float32 Boxes with finite bounds (entries beyond them are clipped: only a pursuer far outside the arena or
    faster than about 6 m/s on ``paper`` is, or on the nonlinear plant faster than its top speed; see
    ``observations.Bounds``), whose fields are defined once, with meanings and bounds, in ``pursuit_env.observations``:
    ``print(env.observation_layout(agent).table())`` shows them for the env's scenario (34 values for a pursuer on
    ``paper``, 32 for the evader) and ``env.observation_layout(agent).split(obs)`` names the slices.  A pursuer sees
    its own state, the other pursuers, the last known evader position (the entry point while it hides), whether it
    is visible, the time since it was seen and the reachable radius, and its zone sensing (nearest boundary vector,
    signed distance, ``n_rays`` ranges).  With ``evader_goals`` both sides also see, per goal, the vector to its
    nearest point and the distance.  While the evader hides, nothing about its true position reaches the
    pursuers.  ``state()`` (``state_space``) is the global state for centralized critics, true evader position
    included.

    ## Rewards
    The pursuers share a team reward each step: ``capture_reward`` on capture, minus ``escape_reward`` on escape,
    minus ``distance_weight * dt *`` (nearest pursuer's horizontal distance to the evader), minus ``zone_penalty``
    per pursuer inside a zone.  The evader receives its negative (zero-sum).  Every agent's ``info`` has ``cost``
    (for a pursuer 1.0 on a step it ends inside a zone, else 0.0, as Safety-Gymnasium does; 0.0 for the evader),
    ``captured``, ``escaped``, ``evader_visible``, ``violation`` (some pursuer is inside a zone) and
    ``pursuers_in_zones``.

    ## Starting State
    Fixed spawns from the scenario, or uniform draws in the spawn regions at least ``spawn_clearance`` from every
    zone, pursuers at least ``min_spawn_distance`` from the evader; pursuers start at rest at their altitudes.
    The pursuers are told the evader's start position.

    ## Episode End
    1. Termination: capture, i.e. a pursuer within ``capture_radius`` horizontally of a *visible* evader.
    2. Termination: escape, the evader inside or on one of the scenario's ``evader_goals`` (none by default); a step
       with both is a capture.
    3. Termination (optional, ``terminate_on_violation``): a pursuer inside a zone.
    4. Truncation: ``max_steps`` steps (with goals: the pursuers held the evader off).

    ## Arguments
    ```python
    pursuit_env.parallel_env(scenario="paper", render_mode=None, evader_policy=None, **scenario_overrides)
    ```
    * ``scenario``: a built-in name (``paper``, ``open``, ``two_zones``, ``urban``, ``paper_escape``,
      ``urban_escape``), a TOML path or a ``Scenario``.
    * ``render_mode``: ``None``, ``"rgb_array"`` (H x W x 3 uint8, matplotlib) or ``"human"`` (the live pygame window
      of ``pursuit_env.window``, the one ``pursuit-play`` shows, paced at ``dt``; needs the ``play`` extra).
    * ``evader_policy``: ``None`` (the evader is an agent), a built-in name (``waypoints``, ``random``, ``flee``,
      ``hide``, ``dash``, ``hide_dash``) or a callable ``obs -> action`` (see ``pursuit_env.evaders``).
    * ``scenario_overrides``: any ``Scenario`` field, e.g. ``uncertainty="worst"``, ``max_steps=300``
      (``max_cycles`` is accepted as PettingZoo's name for ``max_steps``).

    ## Version History
    * v0: initial release.

    >>> import pursuit_env
    >>> env = pursuit_env.parallel_env(scenario="paper")
    >>> obs, infos = env.reset(seed=7)
    >>> sorted(obs)
    ['evader_0', 'pursuer_0', 'pursuer_1', 'pursuer_2']
    >>> obs["pursuer_0"].shape
    (34,)
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "pursuit_evasion_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | Path | Scenario = "paper",
        render_mode: str | None = None,
        evader_policy: str | EvaderPolicy | None = None,
        **scenario_overrides: Any,
    ) -> None:
        self.scenario = load_scenario(scenario, **_max_cycles_alias(scenario_overrides))
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        if render_mode == "human":
            from .window import require_pygame

            require_pygame()  # fail here, saying which extra to install, rather than at the first frame
        self.evader_policy = make_evader_policy(evader_policy) if evader_policy is not None else None
        policies = [self.evader_policy] if self.evader_policy is not None else None
        self.sim = Simulation(self.scenario, n_worlds=1, evader_policies=policies)
        self.team_spec = TeamSpec.from_scenario(self.scenario)
        self.pursuers = list(self.team_spec.names)
        self.possible_agents = self.pursuers + ([] if self.evader_policy is not None else [EVADER])
        self.agents: list[str] = []
        self._pursuer_space = self.sim.pursuer_layout.space()
        self._evader_space = self.sim.evader_layout.space()
        self._pursuer_action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self._evader_action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.state_space = self.sim.state_layout.space()
        self._has_reset = False
        self._renderer = None
        self._window = None
        self._window_closed = False  # the user closed the human window: the env steps on without drawing
        self._overlay: Callable[[Any], None] | None = None
        self._shapes: Callable[[], dict[str, Any]] | None = None
        self.trail: list[np.ndarray] = []

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        """The same object on every call (PettingZoo's API test checks it)."""
        self._check_known(agent)
        return self._evader_space if agent == EVADER else self._pursuer_space

    def action_space(self, agent: str) -> spaces.Box:
        self._check_known(agent)
        return self._evader_action_space if agent == EVADER else self._pursuer_action_space

    def _check_known(self, agent: str) -> None:
        if agent != EVADER and agent not in self.pursuers:
            raise ValueError(f"unknown agent {agent!r}; agents are {[*self.pursuers, EVADER]}")

    def observation_layout(self, agent: str):
        """The ``observations.Layout`` of ``agent``'s observation (``layout.split(obs)`` names its fields)."""
        self._check_known(agent)
        return self.sim.evader_layout if agent == EVADER else self.sim.pursuer_layout

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        self.sim.reset(seeds=[seed])
        self._has_reset = True
        self.agents = self.possible_agents[:]
        self.trail = [self.sim.pursuer_state[0, :, :2].copy()]
        self._evader_trail = [self.sim.evader_position[0].copy()]
        return self._observations(), self._infos(None)

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self._has_reset:
            raise RuntimeError("step() called before reset(); call env.reset(seed=...) first")
        if not self.agents:
            raise RuntimeError("step() called after the episode ended; call env.reset() first")
        pursuer_actions, evader_actions = self._parse_actions(actions)
        outcome = self.sim.step(pursuer_actions, evader_actions)
        if self.render_mode is not None:
            self.trail.append(self.sim.pursuer_state[0, :, :2].copy())
            self._evader_trail.append(self.sim.evader_position[0].copy())
        observations = self._observations()
        team = float(outcome.reward[0])
        rewards = {a: (-team if a == EVADER else team) for a in self.agents}
        terminated = bool(outcome.terminated[0])
        truncated = bool(outcome.truncated[0])
        terminations = dict.fromkeys(self.agents, terminated)
        truncations = dict.fromkeys(self.agents, truncated)
        infos = self._infos(outcome)
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _check_agents(self, actions: dict[str, Any]) -> None:
        for agent in actions:
            if agent not in self.agents:
                raise ValueError(f"action given for agent {agent!r}, which is not live; live agents: {self.agents}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for live agent {missing[0]!r}")

    def _parse_actions(self, actions: dict[str, Any]) -> tuple[np.ndarray, np.ndarray | None]:
        """``(pursuer_actions (1, n, 3), evader_actions (1, 2) or None)`` from the live agents' actions; an unknown or
        missing agent, or a malformed action, raises ``ValueError`` naming the agent."""
        self._check_agents(actions)
        scripted = self.evader_policy is not None
        fast = self._well_formed(actions, scripted)
        if fast is not None:
            return fast
        pursuer_actions = np.stack([check_action(a, actions[a], 3) for a in self.pursuers])[None]
        return pursuer_actions, None if scripted else check_action(EVADER, actions[EVADER], 2)[None]

    def _well_formed(self, actions: dict[str, Any], scripted: bool) -> tuple[np.ndarray, np.ndarray | None] | None:
        """The fast path: the action arrays if every action has its shape and finite entries, else None (then each
        is checked on its own to name the culprit)."""
        try:
            pursuer_actions = np.array([actions[a] for a in self.pursuers], dtype=float)[None]
            evader_actions = None if scripted else np.asarray(actions[EVADER], dtype=float)[None]
        except (TypeError, ValueError):
            return None
        if pursuer_actions.shape != (1, len(self.pursuers), 3):
            return None
        total = pursuer_actions.sum()
        if evader_actions is not None:
            if evader_actions.shape != (1, 2):
                return None
            total = total + evader_actions.sum()
        # a finite sum means finite entries; one that overflows only sends well-formed actions the slow way
        return (pursuer_actions, evader_actions) if math.isfinite(total) else None

    def _observations(self) -> dict[str, np.ndarray]:
        pursuer_obs, evader_obs = self.sim.observe()
        if len(self.agents) == len(self.possible_agents):
            obs = dict(zip(self.pursuers, pursuer_obs[0], strict=True))
        else:
            obs = {agent: pursuer_obs[0, i] for i, agent in enumerate(self.pursuers) if agent in self.agents}
        if EVADER in self.agents:
            obs[EVADER] = evader_obs[0]
        return obs

    def _infos(self, outcome: StepOutcome | None) -> dict[str, dict[str, Any]]:
        """Every live agent's info: the shared fields plus its own ``cost``."""
        shared, cost = self.sim.step_info(0, outcome)
        costs = dict(zip(self.pursuers, cost, strict=True))
        return {a: {"cost": costs.get(a, 0.0), **shared} for a in self.agents}

    def state(self) -> np.ndarray:
        return self.sim.state()[0]

    def ground_truth(self) -> dict[str, Any]:
        """The true world (``pursuer_states`` (n, 6), ``evader_position`` (2,), ``evader_hidden``, ``time``,
        ``entry_point`` or None, ...) for plots and metrics; pursuer policies must not read it."""
        return self.sim.ground_truth(0)

    @property
    def pursuer_uncertainty(self):
        """The ``UncertaintySet`` the true models are drawn from (what a robust controller may know)."""
        return self.team_spec.uncertainty

    # ------------------------------------------------------------------ rendering
    def set_overlay(
        self, draw: Callable[[Any], None] | None = None, shapes: Callable[[], dict[str, Any]] | None = None
    ) -> None:
        """Let a controller show its own state (cells, targets, ellipses) on the frames: ``draw(ax)`` is called on
        the matplotlib axes after the env has drawn each ``rgb_array`` frame; ``shapes()`` returns what the
        ``human`` window draws (the overlay dict of ``pursuit_env.window``, e.g. ``ReferencePursuers.overlay``).
        ``None`` removes either."""
        self._overlay = draw
        self._shapes = shapes

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """The frame of the mode given at construction (``render_mode``).  ``mode`` is accepted for the clients that
        still pass one (RLlib's PettingZoo wrappers call ``render(self.render_mode)``) and ignored, as Gymnasium and
        PettingZoo fix the mode at construction; a value that is not a render mode at all raises ``ValueError``."""
        if mode is not None and mode not in self.metadata["render_modes"]:
            raise ValueError(f"render mode must be None or one of {self.metadata['render_modes']}, got {mode!r}")
        if self.render_mode is None:
            return None
        if not self._has_reset:
            raise RuntimeError("render() called before reset()")
        if self.render_mode == "human":
            self._show()
            return None
        if self._renderer is None:
            from .rendering import Renderer

            self._renderer = Renderer(self.scenario)
        return self._renderer.draw(self.ground_truth(), np.array(self.trail), np.array(self._evader_trail), self._overlay)

    def _show(self) -> None:
        """Draw the live window and wait out the rest of ``dt`` since the last frame (real time).  Closing the window
        (its close button) stops the drawing for the rest of this env's life; the episode and a training loop go on,
        unpaced, as with ``render_mode=None``."""
        if self._window_closed:
            return
        if self._window is None:
            from .window import Window

            self._window = Window(self.scenario, title=f"pursuit-env: {self.scenario.name}", status_lines=1)
            self._clock = self._window.pygame.time.Clock()
        if any(event.type == self._window.pygame.QUIT for event in self._window.events()):  # also answers the system
            self._window.close()
            self._window, self._window_closed = None, True
            return
        truth = self.ground_truth()
        status = f"{self.scenario.name}   t = {truth['time']:.1f} s" + ("   evader hidden" if truth["evader_hidden"] else "")
        shapes = self._shapes() if self._shapes is not None else None
        self._window.draw(truth, np.array(self.trail), np.array(self._evader_trail), shapes, [status])
        self._clock.tick(1.0 / self.scenario.dt)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._window is not None:
            self._window.close()
            self._window = None


def _max_cycles_alias(overrides: dict[str, Any]) -> dict[str, Any]:
    """``max_cycles`` (PettingZoo's name, which its ``max_cycles_test`` and BenchMARL pass) as ``max_steps``; both
    given and different raises ``ValueError``."""
    if "max_cycles" not in overrides:
        return overrides
    overrides = dict(overrides)
    cycles = overrides.pop("max_cycles")
    if "max_steps" in overrides and overrides["max_steps"] != cycles:
        raise ValueError(f"max_cycles={cycles!r} and max_steps={overrides['max_steps']!r} disagree; give one of them")
    overrides["max_steps"] = cycles
    return overrides


def parallel_env(
    scenario: str | Path | Scenario = "paper", render_mode: str | None = None, uniform_spaces: bool = False, **kwargs: Any
) -> ParallelEnv:
    """The ParallelEnv (see ``PursuitEvasionEnv`` for the arguments).  ``uniform_spaces=True`` wraps it in
    ``pursuit_env.uniform.UniformSpaces``: one observation and one action space for every agent."""
    if not isinstance(uniform_spaces, bool):
        raise ValueError(f"uniform_spaces must be True or False, got {uniform_spaces!r}")
    game = PursuitEvasionEnv(scenario=scenario, render_mode=render_mode, **kwargs)
    if uniform_spaces:
        from .uniform import UniformSpaces

        return UniformSpaces(game)
    return game


def env(
    scenario: str | Path | Scenario = "paper", render_mode: str | None = None, uniform_spaces: bool = False, **kwargs: Any
) -> AECEnv:
    """The AEC form of ``parallel_env`` (PettingZoo's ``parallel_to_aec`` conversion)."""
    return parallel_to_aec(parallel_env(scenario=scenario, render_mode=render_mode, uniform_spaces=uniform_spaces, **kwargs))
