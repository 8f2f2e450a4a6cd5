"""``pursuit-play``: key logs, the keyboard, the live window (drawn under SDL's dummy video driver) and replays.

The game of the key log ``HIDE_AND_EMERGE`` on ``paper`` with seed 2: the evader starts at (-1.19, -0.81), goes up
and right into the L-shaped zone (hidden from t = 1.7 s), further in, waits, and leaves by the zone's lower edge
(seen again at t = 3.7 s).
"""

from __future__ import annotations

import json
import subprocess
import sys

import imageio.v3 as iio
import numpy as np
import pytest

import pursuit_env
from train import play as play_module
from train import play_input
from train.keylog import gamepad_keys, keys_to_action, parse_key_log, read_key_log, write_key_log

HIDE_AND_EMERGE = ["up right"] * 17 + ["right"] * 4 + [""] * 8 + ["down"] * 10
SEED = 2


@pytest.fixture(autouse=True)
def dummy_display(monkeypatch):
    """The real drawing code, into memory: no display or Xvfb needed."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")


@pytest.fixture
def key_log(tmp_path):
    path = tmp_path / "hide.keys"
    path.write_text("\n".join(HIDE_AND_EMERGE) + "\n")
    return path


def test_keys_map_to_full_speed_directions():
    assert keys_to_action([]).tolist() == [0.0, 0.0]
    assert keys_to_action(["up"]).tolist() == [0.0, 1.0]
    assert keys_to_action(["a"]).tolist() == [-1.0, 0.0]
    assert keys_to_action(["up", "w"]).tolist() == [0.0, 1.0]  # the same direction twice counts once
    assert keys_to_action(["left", "right"]).tolist() == [0.0, 0.0]  # opposite keys cancel
    diagonal = keys_to_action(["down", "d"])
    assert diagonal.dtype == np.float32 and np.allclose(diagonal, [np.sqrt(0.5), -np.sqrt(0.5)])
    with pytest.raises(ValueError, match="unknown key 'space'"):
        keys_to_action(["space"])
    assert gamepad_keys(0.9, -0.8) == {"right", "up"}  # stick y is down-positive
    assert gamepad_keys(0.3, 0.2) == frozenset()  # inside the dead zone
    assert gamepad_keys(0.0, 0.0, hat=(-1, -1)) == {"left", "down"}  # hat y is up-positive


def test_a_key_log_round_trips_and_a_bad_line_is_named(tmp_path):
    steps = parse_key_log("up\n\nd  w\n")
    assert steps == [{"up"}, set(), {"d", "w"}]
    path = write_key_log(tmp_path / "game.keys", steps)
    assert path.read_text() == "up\n\nw d\n"  # names in a fixed order
    assert read_key_log(path) == steps
    with pytest.raises(ValueError, match=r"game.keys, line 3: unknown key 'Up'"):
        parse_key_log("up\n\nUp\n", "game.keys")
    with pytest.raises(ValueError, match="does not exist"):
        read_key_log(tmp_path / "missing.keys")


def test_the_window_game_hides_emerges_and_its_headless_replay_is_the_same(tmp_path, key_log, monkeypatch, capsys):
    ticks = []
    tick = play_input.WindowLoop.tick
    monkeypatch.setattr(play_input.WindowLoop, "tick", lambda self: ticks.append(1) or tick(self))
    shown = tmp_path / "shown.json"
    common = ["--seed", str(SEED), "--keys", str(key_log), "--max-steps", "100"]
    play_module.cli([
        *common, "--json", str(shown), "--video", str(tmp_path / "game.gif"),
        "--screenshot", str(tmp_path / "last.png"), "--record", str(tmp_path / "again.keys"),
    ])  # fmt: skip
    out = capsys.readouterr().out
    assert "reference vs human on paper" in out and "| mean_emergence_distance |" in out and "behind real time" in out
    assert len(ticks) == len(HIDE_AND_EMERGE) + 1  # the windowed loop ran: a tick per step, one to see the end

    report = json.loads(shown.read_text())
    assert report["config"]["evader"] == "human" and report["config"]["pursuers"] == "reference"
    episode = report["episodes"][0]
    assert episode["steps"] == len(HIDE_AND_EMERGE) and episode["outcome"] == "held"
    [(start, end)] = episode["hidden_intervals"]
    assert start == pytest.approx(1.7) and end == pytest.approx(3.7)
    assert episode["hidden_steps"] == round((end - start) / 0.1)
    assert episode["emergences"] == 1 and episode["mean_emergence_distance"] > 0
    assert episode["zone_violations"] == 0 and episode["cost_of_capture"] > 0
    assert report["aggregate"]["hidden_distance_ratio"] == episode["hidden_distance_ratio"]
    assert "controller_ms_mean" not in episode and report["timing"]["controller_ms_mean"] > 0
    assert (tmp_path / "again.keys").read_text() == key_log.read_text()  # the record is the log replayed

    frame = iio.imread(tmp_path / "last.png")[..., :3]
    assert frame.shape[0] > 400 and frame.shape[1] > 500
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 50  # zones, agents, trails, ellipses, text
    assert (frame != 255).any(axis=2).mean() > 0.05  # not a blank page
    gif = iio.imread(tmp_path / "game.gif", index=None)
    assert len(gif) == len(HIDE_AND_EMERGE) + 1 and not np.array_equal(gif[0], gif[-1])

    headless = tmp_path / "headless.json"
    play_module.cli([*common, "--headless", "--video", "", "--json", str(headless)])
    shown_text, headless_text = shown.read_text(), headless.read_text()
    # bit for bit, but for the wall-clock block that closes the report
    assert shown_text.index('"timing"') == headless_text.index('"timing"') > 0
    assert shown_text.split('"timing"')[0] == headless_text.split('"timing"')[0]


def test_the_live_window_reads_the_keyboard_pauses_restarts_and_quits():
    pygame = pytest.importorskip("pygame")
    from pursuit_env.window import Window

    window = Window(pursuit_env.load_scenario("paper"), title="test")
    game = play_module.Game("greedy", "paper", seed=SEED, window=window, keep_frames=True)
    loop = play_input.WindowLoop(game, play_input.Keyboard(window.pygame), realtime=False)
    start = game.env.unwrapped.ground_truth()["evader_position"]

    def press(key, up=False):
        pygame.event.post(pygame.event.Event(pygame.KEYUP if up else pygame.KEYDOWN, key=key, mod=0))

    press(pygame.K_RIGHT)
    for _ in range(4):
        assert loop.tick()
    press(pygame.K_RIGHT, up=True)
    press(pygame.K_w)
    press(pygame.K_w, up=True)  # a tap between two steps moves one step
    assert loop.tick()
    press(pygame.K_UP)
    press(pygame.K_SPACE)  # space stands still whatever is held
    assert loop.tick()
    assert [sorted(k) for k in game.key_log] == [["right"]] * 4 + [["w"]] + [[]]
    moved = game.env.unwrapped.ground_truth()["evader_position"] - start
    assert np.allclose(moved, [4 * 0.025, 0.025])
    press(pygame.K_p)
    assert loop.tick() and loop.tick() and len(game.key_log) == 6  # paused: frames, no steps
    assert "PAUSED" in game.status(loop.state())[1]
    press(pygame.K_p)
    press(pygame.K_SPACE, up=True)
    assert loop.tick() and game.key_log[-1] == {"up"}
    assert len(game.frames) == 7  # one per step (run() adds the first frame; these ticks are called alone)
    press(pygame.K_r)
    assert loop.tick() and len(game.key_log) == 1 and game.env.unwrapped.ground_truth()["time"] == pytest.approx(0.1)
    pygame.event.post(pygame.event.Event(pygame.QUIT))
    assert not loop.tick()
    game.close()
    assert not pygame.display.get_init()


def test_a_live_game_records_its_keys_in_real_time(tmp_path, monkeypatch, capsys):
    """The command line's live path: held keys from real key events, paced at dt, quit at the end."""
    pygame = pytest.importorskip("pygame")
    run, step = play_input.WindowLoop.run, play_module.Game.step

    def run_holding_d(loop):
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_d, mod=0))
        run(loop)

    def step_then_quit_at_the_end(game, keys):
        step(game, keys)
        if game.over:  # a live game waits at its end for r or q: close the window then
            pygame.event.post(pygame.event.Event(pygame.QUIT))

    monkeypatch.setattr(play_input.WindowLoop, "run", run_holding_d)
    monkeypatch.setattr(play_module.Game, "step", step_then_quit_at_the_end)
    record, report = tmp_path / "live.keys", tmp_path / "live.json"
    play_module.cli(
        ["--pursuers", "greedy", "--max-steps", "5", "--record", str(record), "--json", str(report), "--video", ""]
    )
    assert record.read_text() == "d\n" * 5
    episode = json.loads(report.read_text())["episodes"][0]
    assert episode["steps"] == 5 and episode["outcome"] == "held"
    assert f"written: {report}, {record}" in capsys.readouterr().out


def test_bad_arguments_exit_with_a_message(tmp_path, capsys):
    bad = tmp_path / "bad.keys"
    bad.write_text("up\nleft\njump\n")
    for argv, message in [
        (["--keys", str(bad), "--headless", "--json", "", "--video", ""], "line 3: unknown key 'jump'"),
        (["--headless"], "--headless needs --keys"),
        (["--realtime"], "--realtime needs --keys"),
        (["--video", "game.avi"], "--video must end in .gif or .mp4"),
        (["--json", str(tmp_path / "nowhere" / "x.json")], "does not exist"),
        (["--keys", str(tmp_path / "missing.keys"), "--headless"], "does not exist"),
        (["--pursuers", "nobody", "--keys", str(bad), "--headless"], "pursuer"),
    ]:
        with pytest.raises(SystemExit):
            play_module.cli(argv)
        assert message in capsys.readouterr().err, argv


def test_human_mode_is_the_live_window_with_the_controllers_overlay():
    pygame = pytest.importorskip("pygame")
    import baselines
    from pursuit_env.window import Window

    env = pursuit_env.parallel_env("paper", render_mode="human", evader_policy="hide", max_steps=20)
    controller = baselines.make_pursuer_policy("reference", env)
    env.unwrapped.set_overlay(shapes=controller.overlay)
    obs, _ = env.reset(seed=1)
    controller.reset()
    for _ in range(3):
        obs, *_ = env.step(controller(obs))
    assert controller.overlay()["ellipses"] is not None
    screen = pygame.display.get_surface()
    off_screen = Window(env.unwrapped.scenario, show=False, status_lines=1)  # what a headless video draws on
    assert screen.get_size() == off_screen.size
    frame = pygame.surfarray.array3d(screen).transpose(1, 0, 2)
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20
    trail = np.array(env.unwrapped.trail)
    off_screen.draw(env.unwrapped.ground_truth(), trail, np.array(env.unwrapped._evader_trail), controller.overlay(), ["x"])
    assert np.array_equal(off_screen.frame()[:-40], frame[:-40])  # the same drawing, but for the status text
    env.close()
    assert not pygame.display.get_init()


def test_closing_the_human_window_stops_the_drawing_not_the_episode():
    pygame = pytest.importorskip("pygame")
    env = pursuit_env.parallel_env("paper", render_mode="human", evader_policy="hide", max_steps=20)
    obs, _ = env.reset(seed=1)
    actions = {agent: np.zeros(3, np.float32) for agent in env.agents}
    env.step(actions)
    assert pygame.display.get_init()
    pygame.event.post(pygame.event.Event(pygame.QUIT))  # what the window's close button sends
    env.step(actions)
    assert not pygame.display.get_init()
    for _ in range(3):
        obs, *_ = env.step(actions)  # the episode goes on, the window stays closed
        assert not pygame.display.get_init() and set(obs) == set(env.agents)
    env.close()


def test_the_package_imports_and_replays_headless_without_pygame(tmp_path):
    """Without pygame: the package imports, a headless replay runs, and human mode says what to install."""
    (tmp_path / "game.keys").write_text("d\nd\n\nw\n")
    code = (
        "import sys; sys.modules['pygame'] = None\n"
        "import pursuit_env, train.play\n"
        "report = train.play.cli(['--pursuers', 'greedy', '--keys', 'game.keys', '--headless', '--video', ''])\n"
        "assert report['episodes'][0]['steps'] == 4\n"
        "try:\n    pursuit_env.parallel_env('paper', render_mode='human')\n"
        "except ImportError as exc:\n    print(exc)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert 'pip install "pursuit-env[play]"' in result.stdout
    assert (tmp_path / "play.json").is_file()
