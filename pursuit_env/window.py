"""The live window: a top-down pygame drawing of one world, for ``render_mode="human"`` and ``pursuit-play``.

pygame comes with the ``play`` extra (``pip install "pursuit-env[play]"``, the ``pygame-ce`` package); this
module imports it only when a :class:`Window` is made, so the package imports without it.  The same drawing runs
off screen (``show=False``, no display needed) to make a video of what the window showed.  Under SDL's dummy
video driver (``SDL_VIDEODRIVER=dummy``) the window is drawn in memory, which is how the tests run it.

What a frame shows: the arena with a 1 m grid, the zones (grey), the goals (green), each pursuer (a square in its
colour, its altitude beside it) with its trail, the evader (a red dot, a ring while it hides, inside a circle of
the capture radius) with its trail, and while the evader hides the true reachable set ``B(e(tau), v_max (t -
tau)) ∩ Z_j`` with the entry point.  A controller's overlay (a dict, all keys optional) adds per pursuer its
safety ellipse ``ellipses`` (the (2, 2) matrix ``Q`` of ``{p : (p - c)^T Q (p - c) <= 1}`` around its dummy
evader, or None) and dummy evader ``dummy_evaders`` (n, 2) in the pursuer's colour, and the coverage rule's
``targets`` (n, 2), ``cells`` (shapely polygons) and ``samples`` (m, 2) in red.  Lines of text go in a bar under the arena.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from matplotlib.colors import to_rgb

from .rendering import EVADER_COLOUR, PURSUER_COLOURS
from .scenario import Scenario

PLAY_EXTRA = 'pip install "pursuit-env[play]"'
BACKGROUND = (255, 255, 255)
ZONE_FILL, ZONE_EDGE = (191, 191, 191), (77, 77, 77)
GOAL_FILL, GOAL_EDGE = (184, 224, 184), (46, 125, 50)
GRID = (232, 232, 232)
TEXT = (20, 20, 20)
STATUS_FILL = (245, 245, 245)
LIMIT = 1e5  # pixel coordinates are clipped to +-LIMIT, so an agent far outside the view draws nothing visible


def _rgb(colour: str) -> tuple[int, int, int]:
    r, g, b = to_rgb(colour)
    return round(255 * r), round(255 * g), round(255 * b)


PURSUER_RGB = tuple(_rgb(c) for c in PURSUER_COLOURS)
EVADER_RGB = _rgb(EVADER_COLOUR)


def require_pygame() -> Any:
    """The ``pygame`` module, or ``ImportError`` saying how to install it."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError as exc:
        raise ImportError(f"the live window needs pygame, which comes with the play extra: {PLAY_EXTRA}") from exc
    return pygame


class Window:
    """Draws frames of one scenario with pygame, in a window or off screen.

    :param scenario: the world (arena, zones and goals are drawn once).
    :param show: open the window on the display (False: draw into an off-screen surface only).
    :param title: the window's title.
    :param max_size: the largest size (width, height) in pixels of the arena's drawing; the scale keeps the
        arena's aspect.
    :param status_lines: how many lines of text the bar under the arena holds.

    pygame has one display per process: a second shown ``Window`` takes it over.
    """

    MARGIN = 16
    LINE_HEIGHT = 20

    def __init__(
        self,
        scenario: Scenario,
        show: bool = True,
        title: str = "pursuit-env",
        max_size: tuple[int, int] = (720, 540),
        status_lines: int = 2,
    ) -> None:
        self.pygame = pg = require_pygame()
        self.scenario = scenario
        self.show = show
        xmin, ymin, xmax, ymax = scenario.arena
        self.scale = min(max_size[0] / (xmax - xmin), max_size[1] / (ymax - ymin))
        self.arena_px = (round((xmax - xmin) * self.scale), round((ymax - ymin) * self.scale))
        width = self.arena_px[0] + 2 * self.MARGIN
        self.status_top = self.arena_px[1] + 2 * self.MARGIN
        self.size = (width, self.status_top + status_lines * self.LINE_HEIGHT + 8)
        if show:
            try:
                pg.display.init()
                self.surface = pg.display.set_mode(self.size)
            except pg.error as exc:
                raise RuntimeError(
                    f"cannot open a window ({exc}); without a display, replay a key log headless or set "
                    "SDL_VIDEODRIVER=dummy to draw in memory"
                ) from exc
            pg.display.set_caption(title)
        else:
            self.surface = pg.Surface(self.size)
        pg.font.init()
        self.font = pg.font.Font(None, 20)
        self.small = pg.font.Font(None, 17)
        self.layer = pg.Surface(self.size, pg.SRCALPHA)  # translucent fills
        self.background = self._scene()

    # ------------------------------------------------------------------ coordinates
    def to_pixels(self, xy: Any) -> np.ndarray:
        """World points (..., 2) in metres as pixel coordinates (..., 2), y pointing down."""
        xy = np.asarray(xy, dtype=float)
        xmin, _, _, ymax = self.scenario.arena
        px = np.stack([self.MARGIN + (xy[..., 0] - xmin) * self.scale, self.MARGIN + (ymax - xy[..., 1]) * self.scale], -1)
        return np.clip(px, -LIMIT, LIMIT)

    def _points(self, xy: Any) -> list[list[float]]:
        """The finite points of ``xy`` (m, 2) in pixels."""
        px = self.to_pixels(np.reshape(xy, (-1, 2)))
        return px[np.isfinite(px).all(axis=1)].tolist()

    def _polygon_points(self, polygon: Any) -> list[list[float]]:
        return self._points(np.asarray(polygon.exterior.coords))

    # ------------------------------------------------------------------ drawing
    def _scene(self) -> Any:
        """The static scene: background, grid, arena, zones, goals."""
        pg = self.pygame
        scene = pg.Surface(self.size)
        scene.fill(BACKGROUND)
        xmin, ymin, xmax, ymax = self.scenario.arena
        for x in np.arange(np.ceil(xmin), xmax + 1e-9):
            pg.draw.line(scene, GRID, *self._points([[x, ymin], [x, ymax]]))
        for y in np.arange(np.ceil(ymin), ymax + 1e-9):
            pg.draw.line(scene, GRID, *self._points([[xmin, y], [xmax, y]]))
        for goal in self.scenario.goal_regions:
            points = self._polygon_points(goal)
            pg.draw.polygon(scene, GOAL_FILL, points)
            pg.draw.aalines(scene, GOAL_EDGE, True, points)
        for zone in self.scenario.polygons:
            points = self._polygon_points(zone)
            pg.draw.polygon(scene, ZONE_FILL, points)
            pg.draw.aalines(scene, ZONE_EDGE, True, points)
        pg.draw.rect(scene, TEXT, pg.Rect(self.MARGIN, self.MARGIN, *self.arena_px), width=2)
        pg.draw.rect(scene, STATUS_FILL, pg.Rect(0, self.status_top, self.size[0], self.size[1] - self.status_top))
        return scene

    def draw(
        self,
        truth: Mapping[str, Any],
        pursuer_trail: np.ndarray,
        evader_trail: np.ndarray,
        overlay: Mapping[str, Any] | None = None,
        status: Sequence[str] = (),
    ) -> None:
        """Draw one frame (and show it, in a shown window).

        :param truth: ``Simulation.ground_truth`` of the world.
        :param pursuer_trail: (T, n, 2) past pursuer positions.
        :param evader_trail: (T, 2) past evader positions.
        :param overlay: a controller's state to draw (keys in the module docstring), or None.
        :param status: lines of text for the bar under the arena.
        """
        pg = self.pygame
        self.surface.blit(self.background, (0, 0))
        self.layer.fill((0, 0, 0, 0))
        if truth["entry_point"] is not None and truth["zone_index"] >= 0:
            self._reachable_set(truth)
        self.surface.blit(self.layer, (0, 0))
        self._overlay(overlay or {}, len(truth["pursuer_states"]))
        self._line(evader_trail, EVADER_RGB)
        e = self._points(truth["evader_position"])
        if e:  # a dot (a ring while it hides) inside the capture radius
            pg.draw.circle(self.surface, EVADER_RGB, e[0], max(2, round(self.scenario.capture_radius * self.scale)), width=1)
            pg.draw.circle(self.surface, EVADER_RGB, e[0], 5, width=2 if truth["evader_hidden"] else 0)
        self._pursuers(truth["pursuer_states"], pursuer_trail)
        for k, line in enumerate(status):
            text = self.font.render(line, True, TEXT)
            self.surface.blit(text, (self.MARGIN // 2, self.status_top + 4 + k * self.LINE_HEIGHT))
        if self.show:
            pg.display.flip()

    def _line(self, xy: np.ndarray, colour: tuple[int, int, int], closed: bool = False) -> None:
        points = self._points(xy) if len(xy) else []
        if len(points) > 1:
            self.pygame.draw.aalines(self.surface, colour, closed, points)

    def _reachable_set(self, truth: Mapping[str, Any]) -> None:
        """The evader's reachable set ``B(e(tau), v_max (t - tau)) ∩ Z_j`` (translucent) and its entry point."""
        radius = self.scenario.evader_speed * truth["time_since_seen"]
        zone = self.scenario.polygons[truth["zone_index"]]
        reach = shapely.Point(truth["entry_point"]).buffer(max(radius, 1e-3), 32).intersection(zone)
        for part in getattr(reach, "geoms", [reach]):
            if part.geom_type == "Polygon" and not part.is_empty:
                points = self._polygon_points(part)
                if len(points) > 2:
                    self.pygame.draw.polygon(self.layer, (*EVADER_RGB, 56), points)
        self._cross(truth["entry_point"], EVADER_RGB, 5)

    def _cross(self, xy: Any, colour: tuple[int, int, int], size: int, plus: bool = False) -> None:
        pg = self.pygame
        for x, y in self._points(xy):
            if plus:
                pg.draw.line(self.surface, colour, (x - size, y), (x + size, y), 2)
                pg.draw.line(self.surface, colour, (x, y - size), (x, y + size), 2)
            else:
                pg.draw.line(self.surface, colour, (x - size, y - size), (x + size, y + size), 2)
                pg.draw.line(self.surface, colour, (x - size, y + size), (x + size, y - size), 2)

    def _overlay(self, overlay: Mapping[str, Any], n: int) -> None:
        """A controller's safety ellipses and dummy evaders (per pursuer, its colour) and coverage state (red)."""
        pg = self.pygame
        dummies = overlay.get("dummy_evaders")
        ellipses = overlay.get("ellipses") or [None] * n
        if dummies is not None:
            for i, (centre, Q) in enumerate(zip(np.reshape(dummies, (-1, 2)), ellipses, strict=False)):
                colour = PURSUER_RGB[i % len(PURSUER_RGB)]
                if Q is not None:
                    self._line(ellipse_outline(centre, Q), colour, closed=True)
                self._cross(centre, colour, 4)
        for cell in overlay.get("cells") or []:
            for part in getattr(cell, "geoms", [cell]):
                if part.geom_type == "Polygon" and not part.is_empty:
                    self._line(np.asarray(part.exterior.coords), EVADER_RGB, closed=True)
        samples = overlay.get("samples")
        if samples is not None:
            for point in self._points(samples):
                pg.draw.circle(self.surface, EVADER_RGB, point, 1)
        targets = overlay.get("targets")
        if targets is not None:
            self._cross(targets, EVADER_RGB, 6, plus=True)

    def _pursuers(self, states: np.ndarray, trail: np.ndarray) -> None:
        """Each pursuer with its trail and altitude label."""
        pg = self.pygame
        trail = np.asarray(trail, dtype=float).reshape(-1, len(states), 2)
        for i, state in enumerate(np.asarray(states, dtype=float)):
            colour = PURSUER_RGB[i % len(PURSUER_RGB)]
            self._line(trail[:, i], colour)
            centre = self._points(state[:2])
            if not centre:
                continue
            (x, y), half = centre[0], 6
            pg.draw.rect(self.surface, colour, pg.Rect(round(x) - half, round(y) - half, 2 * half, 2 * half))
            label = self.small.render(f"{state[2]:.2f} m", True, colour)
            self.surface.blit(label, (round(x) + half + 2, round(y) - half - 10))

    # ------------------------------------------------------------------ output and input
    def frame(self, scale: float = 1.0) -> np.ndarray:
        """The last drawn frame as an (H, W, 3) uint8 array, ``scale`` times the window's size (smoothed)."""
        surface = self.surface
        if scale != 1.0:
            size = (max(1, round(self.size[0] * scale)), max(1, round(self.size[1] * scale)))
            surface = self.pygame.transform.smoothscale(surface, size)
        return np.ascontiguousarray(self.pygame.surfarray.array3d(surface).transpose(1, 0, 2))

    def save(self, path: str | Path) -> Path:
        """Write the last drawn frame to ``path`` (PNG, or any format pygame writes by the suffix)."""
        path = Path(path)
        self.pygame.image.save(self.surface, str(path))
        return path

    def events(self) -> list[Any]:
        """The input events since the last call (keyboard, gamepad, window close); none off screen.  A shown window
        must be asked regularly, or the system deems it unresponsive."""
        return self.pygame.event.get() if self.show else []

    def close(self) -> None:
        """Close the window (the display, if this window still holds it)."""
        if self.show and self.pygame.display.get_init() and self.pygame.display.get_surface() is self.surface:
            self.pygame.display.quit()
        self.show = False


def ellipse_outline(centre: Any, Q: Any, n: int = 48) -> np.ndarray:
    """Points (n, 2) on the ellipse ``{p : (p - centre)^T Q (p - centre) = 1}`` (``Q`` symmetric positive definite)."""
    w, V = np.linalg.eigh(np.asarray(Q, dtype=float))
    angle = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    circle = np.stack([np.cos(angle), np.sin(angle)])
    return np.asarray(centre, dtype=float) + (V @ (circle / np.sqrt(np.maximum(w, 1e-12))[:, None])).T
