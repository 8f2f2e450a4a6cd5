"""The windowed loop of ``pursuit-play``: where each step's keys come from (the keyboard and a gamepad, or a key
log) and the controls (pause, restart, quit).

The loop is one :meth:`WindowLoop.tick` at a time: read the window's events, take one env step unless paused or
ended, draw the frame.  ``run`` paces the ticks at ``dt`` in real time; a test can call ``tick`` itself.
"""

from __future__ import annotations

from typing import Any

from .keylog import Keys, gamepad_keys

CONTROL_KEYS = {"pause": ("p",), "restart": ("r",), "quit": ("q", "escape")}


class Keyboard:
    """The direction keys a person holds, from the window's key events and any attached gamepad.

    A key pressed and released between two steps still counts for the next step (a short tap moves the evader one
    step); space held stands still whatever else is held.

    :param pygame: the ``pygame`` module (its display initialised by the window).
    """

    def __init__(self, pygame: Any) -> None:
        self.pygame = pg = pygame
        self.names = {
            pg.K_UP: "up", pg.K_DOWN: "down", pg.K_LEFT: "left", pg.K_RIGHT: "right",
            pg.K_w: "w", pg.K_a: "a", pg.K_s: "s", pg.K_d: "d",
        }  # fmt: skip
        self.held: set[str] = set()
        self.pressed: set[str] = set()  # pressed since the last step
        self.still = False
        pg.joystick.init()
        self.pads = {pad.get_instance_id(): pad for pad in map(pg.joystick.Joystick, range(pg.joystick.get_count()))}

    def handle(self, event: Any) -> None:
        """Track held keys and attached gamepads from one event."""
        pg = self.pygame
        if event.type in (pg.KEYDOWN, pg.KEYUP):
            down = event.type == pg.KEYDOWN
            if event.key == pg.K_SPACE:
                self.still = down
            name = self.names.get(event.key)
            if name is not None and down:
                self.held.add(name)
                self.pressed.add(name)
            elif name is not None:
                self.held.discard(name)
        elif event.type == pg.JOYDEVICEADDED:
            pad = pg.joystick.Joystick(event.device_index)
            self.pads[pad.get_instance_id()] = pad
        elif event.type == pg.JOYDEVICEREMOVED:
            self.pads.pop(event.instance_id, None)

    def keys(self) -> Keys:
        """The keys for the next step: those held, tapped since the last step, or steered by a gamepad."""
        keys = set(self.held | self.pressed)
        self.pressed.clear()
        for pad in self.pads.values():
            x, y = (pad.get_axis(0), pad.get_axis(1)) if pad.get_numaxes() >= 2 else (0.0, 0.0)
            hat = pad.get_hat(0) if pad.get_numhats() else (0, 0)
            keys |= gamepad_keys(x, y, hat)
        return frozenset() if self.still else frozenset(keys)

    def rewind(self) -> None:
        """A restart keeps what is held."""


class Replay:
    """The keys of a key log, one step at a time.

    :param steps: each step's keys (``keylog.read_key_log``).
    """

    def __init__(self, steps: list[Keys]) -> None:
        self.steps = steps
        self.index = 0

    def handle(self, event: Any) -> None:
        """A replay ignores the direction keys."""

    def keys(self) -> Keys | None:
        """The next step's keys, or None at the end of the log."""
        if self.index >= len(self.steps):
            return None
        self.index += 1
        return self.steps[self.index - 1]

    def rewind(self) -> None:
        self.index = 0


class WindowLoop:
    """A game in a shown window: each tick reads the events, steps once unless paused or ended, draws a frame.

    A live game (a :class:`Keyboard`) waits at its end for a restart or quit; a replay (a :class:`Replay`) stops
    at the end of the episode or of the key log.

    :param game: the ``train.play.Game``, with a shown window.
    :param source: a :class:`Keyboard` or :class:`Replay`.
    :param realtime: ``run`` paces the ticks at the scenario's ``dt`` (else as fast as they run).
    """

    def __init__(self, game: Any, source: Keyboard | Replay, realtime: bool = True) -> None:
        self.game = game
        self.source = source
        self.realtime = realtime
        self.pygame = pg = game.window.pygame
        self.controls = {pg.key.key_code(name): action for action, names in CONTROL_KEYS.items() for name in names}
        self.paused = False
        self.quit = False
        self.replay = isinstance(source, Replay)

    def handle(self, event: Any) -> None:
        """Controls (pause, restart, quit, closing the window) and the source's keys."""
        pg = self.pygame
        action = self.controls.get(event.key) if event.type == pg.KEYDOWN else None
        if event.type == pg.QUIT or action == "quit":
            self.quit = True
        elif action == "pause":
            self.paused = not self.paused
        elif action == "restart":
            self.game.restart()
            self.source.rewind()
            self.game.draw(keep=True)
        else:
            self.source.handle(event)

    def tick(self) -> bool:
        """One pass of the loop; False once it should end (quit, or a replay's end)."""
        for event in self.game.window.events():
            self.handle(event)
        if self.quit:
            return False
        stepped = False
        if not self.paused and not self.game.over:
            keys = self.source.keys()
            if keys is None:
                return False
            self.game.step(keys)
            stepped = True
        elif self.replay and self.game.over:
            return False
        self.game.draw(self.state(), keep=stepped)
        return True

    def state(self) -> str:
        """The second line of the text bar ("" for the game's default)."""
        if self.paused:
            return "PAUSED: p to go on, r restart, q quit"
        if self.game.over:
            return f"{self.game.outcome()}: r to play again, q to quit"
        if self.replay:
            return f"replay: step {self.source.index} of {len(self.source.steps)} (p pause, r restart, q quit)"
        return ""

    def run(self) -> None:
        """Draw the first frame, then tick until the end, at ``dt`` per tick if ``realtime``."""
        clock = self.pygame.time.Clock()
        self.game.draw(self.state(), keep=True)
        while self.tick():
            if self.realtime:
                clock.tick(1.0 / self.game.scenario.dt)
