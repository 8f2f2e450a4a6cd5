"""The paper's Figure 4 for one evaluated episode: trajectories above, nearest-pursuer distance below."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Polygon as PolygonPatch

from pursuit_env.rendering import EVADER_COLOUR, PURSUER_COLOURS
from pursuit_env.scenario import Scenario

from .metrics import EpisodeTrace


def plot_episode(trace: EpisodeTrace, scenario: Scenario, path: str | Path, title: str = "") -> Path:
    """Write Figure 4 of the paper for ``trace`` to ``path`` (any matplotlib format, e.g. .png, .pdf).

    Top: pursuer trajectories (final positions circled), the evader in red, zones grey, goals green.  Bottom: the
    minimum distance from any pursuer to the evader over time, hidden intervals shaded, and the reachable bound
    ``v_max (t - tau)`` dashed red.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = Figure(figsize=(7.0, 8.0), dpi=110)
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, gridspec_kw={"height_ratios": [3, 2]})
    xmin, ymin, xmax, ymax = scenario.arena
    for poly in scenario.polygons:
        top.add_patch(PolygonPatch(np.asarray(poly.exterior.coords), closed=True, fc="0.8", ec="0.4"))
    for goal in scenario.goal_regions:
        top.add_patch(PolygonPatch(np.asarray(goal.exterior.coords), closed=True, fc="#b8e0b8", ec="#2e7d32"))
    pursuers = np.array(trace.pursuers)
    evader = np.array(trace.evader)
    for i in range(pursuers.shape[1]):
        colour = PURSUER_COLOURS[i % len(PURSUER_COLOURS)]
        top.plot(pursuers[:, i, 0], pursuers[:, i, 1], color=colour, lw=1.2, label=f"pursuer {i}")
        top.plot(*pursuers[-1, i], "o", color=colour, ms=8, mfc="none")
    top.plot(evader[:, 0], evader[:, 1], color=EVADER_COLOUR, lw=1.5, label="evader")
    top.plot(*evader[-1], "o", color=EVADER_COLOUR, ms=8, mfc="none")
    top.set_xlim(xmin, xmax)
    top.set_ylim(ymin, ymax)
    top.set_aspect("equal")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.legend(loc="upper right", fontsize=7)
    top.set_title(title, fontsize=9)

    t = np.array(trace.time)
    hidden = np.array(trace.hidden)
    bottom.plot(t, trace.min_distance, color="k", lw=1.2, label="min pursuer-evader distance")
    bottom.plot(t, trace.bound, "--", color=EVADER_COLOUR, lw=1.2, label=r"reachable bound $v_{max}(t-\tau)$")
    for start, stop in _intervals(hidden):
        bottom.axvspan(t[start], t[min(stop, len(t) - 1)], color="0.85", lw=0)
    bottom.set_xlabel("time [s]")
    bottom.set_ylabel("distance [m]")
    bottom.set_xlim(t[0], t[-1] if len(t) > 1 else 1.0)
    bottom.set_ylim(bottom=0)
    bottom.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    return path


def _intervals(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges ``[start, stop)`` where ``mask`` is true."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True))
