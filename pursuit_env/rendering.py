"""Top-down matplotlib rendering of one world (``render_mode="rgb_array"``), and writing episodes to GIF / MP4.

The static scene (arena, zones, the evader's goals in green) is drawn once; each frame redraws only the moving parts.
The view is fixed to the arena with a margin, so an agent that leaves it simply goes out of frame.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle
from matplotlib.patches import Polygon as PolygonPatch

from .scenario import Scenario

PURSUER_COLOURS = ("tab:green", "tab:blue", "tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
EVADER_COLOUR = "tab:red"


class Renderer:
    """Draws frames of one scenario off screen (matplotlib's Agg canvas); the live window is ``window.Window``.

    :param scenario: the world (arena and zones are drawn once).
    :param size: figure size in inches (width, height); the frame is ``100 * size`` pixels.
    """

    def __init__(self, scenario: Scenario, size: tuple[float, float] | None = None) -> None:
        self.scenario = scenario
        xmin, ymin, xmax, ymax = scenario.arena
        if size is None:
            aspect = (ymax - ymin) / (xmax - xmin)
            size = (6.0, max(3.0, min(8.0, 6.0 * aspect)) + 0.4)
        self.figure = Figure(figsize=size, dpi=100)
        FigureCanvasAgg(self.figure)
        self.ax = self.figure.add_axes((0.11, 0.09, 0.86, 0.84))
        margin = 0.05 * max(xmax - xmin, ymax - ymin)
        self.ax.set_xlim(xmin - margin, xmax + margin)
        self.ax.set_ylim(ymin - margin, ymax + margin)
        self.ax.set_aspect("equal")
        self.ax.set_xlabel("x [m]")
        self.ax.set_ylabel("y [m]")
        self.ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False, lw=1.5, ec="black"))
        for poly in scenario.polygons:
            self.ax.add_patch(PolygonPatch(np.asarray(poly.exterior.coords), closed=True, fc="0.75", ec="0.3", lw=1))
        for goal in scenario.goal_regions:
            self.ax.add_patch(PolygonPatch(np.asarray(goal.exterior.coords), closed=True, fc="#b8e0b8", ec="#2e7d32", lw=1))
        self._dynamic: list[Any] = []

    def draw(
        self,
        truth: dict[str, Any],
        pursuer_trail: np.ndarray,
        evader_trail: np.ndarray,
        overlay: Callable[[Any], None] | None = None,
    ) -> np.ndarray:
        """Draw one frame and return it as an (H, W, 3) uint8 array.

        :param truth: ``Simulation.ground_truth`` of the world.
        :param pursuer_trail: (T, n, 2) past pursuer positions.
        :param evader_trail: (T, 2) past evader positions.
        :param overlay: ``draw(ax)`` for a controller's own artists (removed again before the next frame).
        """
        ax = self.ax
        for artist in self._dynamic:
            artist.remove()
        before = set(ax.get_children())
        s = self.scenario
        if truth["entry_point"] is not None and truth["zone_index"] >= 0:
            self._draw_reachable_set(truth)
        if len(evader_trail) > 1:
            ax.plot(evader_trail[:, 0], evader_trail[:, 1], "-", color=EVADER_COLOUR, lw=1, alpha=0.6)
        e = truth["evader_position"]
        ax.add_patch(
            Circle(e, max(s.capture_radius, 0.04), fill=not truth["evader_hidden"], ec=EVADER_COLOUR, fc=EVADER_COLOUR, lw=1.5)
        )
        self._draw_pursuers(truth["pursuer_states"], pursuer_trail)
        ax.set_title(
            f"{s.name}   t = {truth['time']:.1f} s   " + ("evader hidden" if truth["evader_hidden"] else ""), fontsize=9
        )
        if overlay is not None:
            overlay(ax)
        self._dynamic = [a for a in ax.get_children() if a not in before]
        self.figure.canvas.draw()
        return np.asarray(self.figure.canvas.buffer_rgba())[..., :3].copy()

    def _draw_reachable_set(self, truth: dict[str, Any]) -> None:
        """The evader's reachable set ``B(e(tau), v_max (t - tau)) ∩ Z_j`` and its entry point."""
        radius = self.scenario.evader_speed * truth["time_since_seen"]
        zone = self.scenario.polygons[truth["zone_index"]]
        reach = shapely.Point(truth["entry_point"]).buffer(max(radius, 1e-3), 32).intersection(zone)
        for part in getattr(reach, "geoms", [reach]):
            if part.geom_type == "Polygon" and not part.is_empty:
                self.ax.add_patch(PolygonPatch(np.asarray(part.exterior.coords), closed=True, fc=EVADER_COLOUR, alpha=0.15))
        self.ax.plot(*truth["entry_point"], "x", color=EVADER_COLOUR, ms=6)

    def _draw_pursuers(self, states: np.ndarray, trail: np.ndarray) -> None:
        """Each pursuer with its trail and altitude label."""
        for i, state in enumerate(states):
            colour = PURSUER_COLOURS[i % len(PURSUER_COLOURS)]
            if len(trail) > 1:
                self.ax.plot(trail[:, i, 0], trail[:, i, 1], "-", color=colour, lw=1)
            self.ax.plot(state[0], state[1], "s", color=colour, ms=7)
            self.ax.annotate(
                f"{state[2]:.2f} m",
                (state[0], state[1]),
                textcoords="offset points",
                xytext=(5, 5),
                fontsize=7,
                color=colour,
                annotation_clip=True,
            )

    def close(self) -> None:
        self.figure.clear()


def save_video(frames: Sequence[np.ndarray], path: str | Path, fps: int = 10) -> Path:
    """Write frames ((H, W, 3) uint8) to ``path``: ``.gif`` always works; ``.mp4`` needs ffmpeg (imageio-ffmpeg or
    an ``ffmpeg`` on PATH)."""
    import imageio.v3 as iio

    path = Path(path)
    if not frames:
        raise ValueError("frames must hold at least one frame")
    suffix = path.suffix.lower()
    if suffix == ".gif":
        iio.imwrite(path, np.stack(frames), extension=".gif", duration=1000 / fps, loop=0)
    elif suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            if shutil.which("ffmpeg") is None:
                raise ValueError("writing .mp4 needs ffmpeg: pip install imageio-ffmpeg, or write a .gif") from None
        iio.imwrite(path, np.stack(frames), extension=".mp4", fps=fps)
    else:
        raise ValueError(f"video path must end in .gif or .mp4, got {path.name!r}")
    return path
