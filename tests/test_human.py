"""Human teaching, headless: key events through pygame's queue (SDL_VIDEODRIVER=dummy), pause, Esc,
recording into a real MLflow store, exact replay, the paper protocol's phases, one-line errors, and a
screenshot of the window."""

from __future__ import annotations

import os

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ["SDL_AUDIODRIVER"] = "dummy"
os.environ["PYGAME_HIDE_SUPPORT_PROMPT"] = "1"

import json
import shutil
import subprocess
import sys
import threading
import time
from itertools import pairwise
from pathlib import Path

import gymnasium as gym
import numpy as np
import pygame
import pytest
from mlflow.tracking import MlflowClient

from harness.config import RunConfig
from harness.human.keymap import feedback_from_keys, keymap_for
from harness.human.session import Session, config_to_dict
from harness.human.teach import human_config, plan_session, replay_session, replay_teacher, run_session
from harness.human.teacher import HumanTeacher
from harness.human.window import MINUS_COLOUR, PLUS_COLOUR, WINDOW_SIZE, Controls, Fonts, View, compose, open_window
from harness.loop import train
from harness.teachers import FeedbackContext, make_teacher
from harness.tracking import MlflowTracker
from tests.conftest import ROOT, TINY
from tests.conftest import run_cli as _run_cli

PENDULUM, LANDER = "Pendulum-v1", "LunarLanderContinuous-v3"
#: Where a copy of the screenshots goes for a person to look at (set by whoever wants to look).
SCREENSHOT_DIR = os.environ.get("PPMP_SCREENSHOT_DIR")


def run_cli(*args: str, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    """The real CLI, importing this checkout's code even from another working directory."""
    return _run_cli(*args, cwd=cwd, env={"PYTHONPATH": str(ROOT), **(env or {})})


def key(k: int, up: bool = False) -> pygame.event.Event:
    return pygame.event.Event(pygame.KEYUP if up else pygame.KEYDOWN, key=k)


SPACE, ESC, ENTER = key(pygame.K_SPACE), key(pygame.K_ESCAPE), key(pygame.K_RETURN)


@pytest.fixture(scope="module")
def shared_store(tmp_path_factory, new_store) -> str:
    """One real SQLite store for the module (creating one costs seconds); each test its own experiment."""
    return new_store(tmp_path_factory.mktemp("store") / "mlflow.db")


@pytest.fixture
def window():
    w = open_window("test")
    pygame.event.clear()
    yield w
    w.close()


def scripted(script: dict[tuple[int, int], list[pygame.event.Event]]) -> type[HumanTeacher]:
    """A HumanTeacher whose keyboard is a script: at (episode, step) the events are posted to pygame's
    queue just before the real feedback() reads it. Each instance (each phase) plays the script anew."""

    class Scripted(HumanTeacher):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.script = {k: list(v) for k, v in script.items()}

        def feedback(self, obs, action, ctx):
            for event in self.script.pop((ctx.episode, ctx.step), []):
                pygame.event.post(event)
            return super().feedback(obs, action, ctx)

    return Scripted


def config(agent="ppmp", env=PENDULUM, episodes=3, steps=25, seed=0, **kw) -> RunConfig:
    return human_config(RunConfig(env_id=env, agent=agent, seed=seed, episodes=episodes,
                                  agent_overrides=dict(TINY), max_episode_steps=steps, eval_every=0, **kw))


def teacher_for(window, env_id, script, fps=1000.0, **kw) -> HumanTeacher:
    n = gym.make(env_id).action_space.shape[0]
    return scripted(script)(window, Controls(keymap_for(env_id, n), fps=fps), **kw)


# -- keys -> h ------------------------------------------------------------------------------------------

def test_posted_key_events_give_h_per_dimension_held_keys_repeat_and_taps_count_once(window):
    controls = Controls(keymap_for(LANDER, 2), fps=20)

    def after(*events):
        for e in events:
            pygame.event.post(e)
        window.pump(controls)
        h = controls.feedback().tolist()
        controls.step_done()
        return h

    # LunarLander: Up/Down on dimension 0 (main engine), Left/Right on dimension 1 (lateral engines).
    assert after(key(pygame.K_UP)) == [1, 0]
    assert after() == [1, 0]  # held: feedback on every step until released
    assert after(key(pygame.K_LEFT)) == [1, -1]
    assert after(key(pygame.K_RIGHT)) == [1, 0]  # both of a pair: no feedback on that dimension
    assert after(key(pygame.K_LEFT, up=True)) == [1, 1]
    assert after(key(pygame.K_UP, up=True), key(pygame.K_RIGHT, up=True)) == [0, 0]
    assert after(key(pygame.K_DOWN), key(pygame.K_DOWN, up=True)) == [-1, 0]  # a tap between two steps
    assert after() == [0, 0]
    assert after(key(pygame.K_a)) == [0, 0]  # not a key of this env
    assert after(key(pygame.K_RIGHT), pygame.event.Event(pygame.WINDOWFOCUSLOST)) == [0, 1]  # the tap counts
    assert after() == [0, 0]  # but losing focus released it (its KEYUP will never come)
    # speed and stop keys
    assert controls.fps == 20
    after(key(pygame.K_PLUS))
    assert controls.fps == 30
    after(key(pygame.K_MINUS), key(pygame.K_KP_MINUS))
    assert controls.fps == 15
    assert controls.stop is None
    after(ENTER)
    assert controls.stop is None  # Enter only skips demo and practice runs
    after(pygame.event.Event(pygame.QUIT))
    assert controls.stop == "closed"


def test_feedback_from_keys_is_the_pure_rule_and_generic_maps_follow_the_issue():
    km = keymap_for("SomeEnv-v0", 3)
    assert [(a.minus_key, a.plus_key) for a in km.axes] == [("left", "right"), ("down", "up"), ("a", "d")]
    assert feedback_from_keys({"right", "down"}, km).tolist() == [1, -1, 0]
    assert feedback_from_keys({"left", "right", "d"}, km).tolist() == [0, 0, 1]
    assert keymap_for(LANDER, 2).axes[0].quantity == "main engine"  # gymnasium's dimension 0
    with pytest.raises(ValueError, match="1 to 6 action dimensions"):
        keymap_for("Big-v0", 7)


def test_documented_directions_match_the_rendering():
    """The key map's words, checked against gymnasium's frames: Pendulum +1 torque turns the pendulum
    counter-clockwise on screen; LunarLander +1 lateral moves the lander right, +1 main engine up."""
    env = gym.make(PENDULUM, render_mode="rgb_array")
    env.reset(seed=0)

    def rod_tip(frame):
        rod = np.all(np.abs(frame.astype(int) - (204, 77, 77)) < 12, axis=-1)
        ys, xs = np.nonzero(rod)
        far = np.argmax((xs - frame.shape[1] / 2) ** 2 + (ys - frame.shape[0] / 2) ** 2)
        return xs[far] - frame.shape[1] / 2, frame.shape[0] / 2 - ys[far]  # y up

    def turn(theta, u):
        env.unwrapped.state = np.array([theta, 0.0])
        x0, y0 = rod_tip(env.render())
        for _ in range(4):
            env.step(np.array([u], np.float32))
        x1, y1 = rod_tip(env.render())
        return np.sign(x0 * y1 - y0 * x1)  # +1: counter-clockwise on screen

    km = keymap_for(PENDULUM, 1).axes[0]
    assert km.plus_key == "right" and "counter-clockwise" in km.plus_meaning
    assert turn(0.0, 2.0) == 1 and turn(np.pi, 2.0) == 1 and turn(0.0, -2.0) == -1
    env.close()

    lander = gym.make(LANDER, render_mode="rgb_array")

    def lander_at(action, steps=25):
        obs, _ = lander.reset(seed=3)
        for _ in range(steps):
            obs, *_ = lander.step(np.asarray(action, np.float32))
        frame = lander.render()[:330]  # above the ground
        body = np.all(np.abs(frame.astype(int) - (128, 102, 230)) < 20, axis=-1)  # the lander's purple
        ys, xs = np.nonzero(body)
        return xs.mean(), ys.mean(), obs[1]

    still, right, left = (lander_at(a) for a in ([-1, 0], [-1, 1], [-1, -1]))
    assert right[0] > still[0] + 3 and left[0] < still[0] - 3
    early = lander_at([-1, 0], 10)
    assert early[1] < still[1] and early[2] > still[2]  # falling: down on screen as world y drops
    assert lander_at([1, 0], 10)[2] > early[2] + 0.01  # the main engine lifts it
    lander.close()


# -- the teacher in the loop -------------------------------------------------------------------------

def test_teacher_feedback_records_events_and_returns_none_without_keys(window):
    env = gym.make(PENDULUM, render_mode="rgb_array")
    env.reset(seed=0)
    t = teacher_for(window, PENDULUM, {(1, 0): [SPACE, key(pygame.K_RIGHT)], (1, 2): [key(pygame.K_RIGHT, True)],
                                       (1, 3): [key(pygame.K_LEFT)]})
    t.attach(env)
    hs = [t.feedback(None, None, FeedbackContext(1, k)) for k in range(5)]
    assert [None if h is None else h.tolist() for h in hs] == [[1.0], [1.0], None, [-1.0], [-1.0]]
    assert [(e.episode, e.step, e.h) for e in t.events] == [(1, 0, (1.0,)), (1, 1, (1.0,)), (1, 3, (-1.0,)),
                                                            (1, 4, (-1.0,))]
    assert all(b.t >= a.t for a, b in pairwise(t.events))
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        t.attach(gym.make(PENDULUM))


def test_pause_stops_the_env_and_space_resumes(window):
    t = teacher_for(window, PENDULUM, {(1, 0): [SPACE, key(pygame.K_RIGHT)], (1, 5): [SPACE]})
    seen: dict[str, list] = {"states": [], "steps": []}

    def watch() -> None:
        deadline = time.monotonic() + 30
        while not t.view.paused and time.monotonic() < deadline:
            time.sleep(0.005)
        for _ in range(6):
            seen["states"].append(t.env.unwrapped.state.copy())
            seen["steps"].append(t.env.get_wrapper_attr("_elapsed_steps"))
            time.sleep(0.05)
        pygame.event.post(SPACE)  # resume, from another thread as a person would

    watcher = threading.Thread(target=watch)
    watcher.start()
    result = train(config(episodes=1, steps=12).resolve(), teacher=t, render_mode="rgb_array")
    watcher.join()
    assert seen["steps"] == [5] * 6  # paused before step 5: the env did not step
    assert all(np.array_equal(s, seen["states"][0]) for s in seen["states"])
    assert result.ended_by is None and result.records[0].steps == 12  # and it went on after Space
    times = {e.step: e.t for e in t.events}
    assert times[5] - times[4] >= 0.25 and len(t.events) == 12


def test_esc_ends_the_session_and_the_finished_episodes_are_in_the_store(window, shared_store, tmp_path):
    store = shared_store
    tracker = MlflowTracker(store, "human")
    t_cls = scripted({(1, 0): [SPACE, key(pygame.K_LEFT)], (3, 4): [ESC]})
    outcome, = run_session(config(episodes=5, steps=10), "P01", plan_session("none", 1, 7, 5), window,
                           Controls(keymap_for(PENDULUM, 1), fps=1000), tracker, teacher_cls=t_cls)
    assert outcome.result.ended_by == "esc" and len(outcome.result.records) == 2
    client = MlflowClient(store)
    run = client.get_run(outcome.run_id)
    assert run.info.status == "FINISHED"
    assert client.get_experiment(run.info.experiment_id).name == "human"
    tags = run.data.tags
    assert (tags["teacher"], tags["participant"], tags["seed"], tags["ended_by"]) == ("human", "P01", "7", "esc")
    assert [m.step for m in client.get_metric_history(run.info.run_id, "train/return")] == [1, 2]
    local = Path(client.download_artifacts(run.info.run_id, "", str(tmp_path)))
    assert {"session.json", "episodes.csv", "checkpoint.pt", "config.yaml"} <= {p.name for p in local.iterdir()}
    session = Session.load(local / "session.json")
    assert session.episodes_finished == 2 and session.ended_by == "esc" and session.participant == "P01"
    assert session.returns == outcome.result.train_returns
    assert {e.episode for e in session.events} == {1, 2, 3}  # the events of the unfinished episode are kept too
    assert all(e.h == (-1.0,) for e in session.events)
    assert len((local / "episodes.csv").read_text().strip().splitlines()) == 1 + 2


def test_esc_before_any_episode_finishes_marks_the_run_killed(window, shared_store):
    store = shared_store
    tracker = MlflowTracker(store, "human-killed")
    outcome, = run_session(config(episodes=2, steps=10), "P02", plan_session("none", 1, 0, 2), window,
                           Controls(keymap_for(PENDULUM, 1), fps=1000), tracker,
                           teacher_cls=scripted({(1, 0): [ESC]}))
    assert outcome.status == "KILLED" and outcome.result.records == []
    assert MlflowClient(store).get_run(outcome.run_id).info.status == "KILLED"


# -- replay ----------------------------------------------------------------------------------------

def varied_script():
    return {(1, 0): [SPACE, key(pygame.K_RIGHT)], (1, 9): [key(pygame.K_RIGHT, True)],
            (1, 15): [key(pygame.K_LEFT)], (2, 3): [key(pygame.K_LEFT, True), key(pygame.K_RIGHT)],
            (2, 20): [key(pygame.K_RIGHT, True)], (3, 2): [key(pygame.K_LEFT)], (3, 4): [key(pygame.K_LEFT, True)]}


@pytest.mark.parametrize("env_id, script", [
    (PENDULUM, varied_script()),
    # LunarLander draws engine particles only when rendering: the physics must not notice.
    (LANDER, {(1, 0): [SPACE, key(pygame.K_UP), key(pygame.K_RIGHT)], (2, 5): [key(pygame.K_UP, True)],
              (3, 1): [key(pygame.K_RIGHT, True), key(pygame.K_LEFT)]}),
])
def test_a_replayed_session_gives_the_identical_return_sequence(window, env_id, script):
    cfg = config(env=env_id, episodes=3, steps=25)
    t = teacher_for(window, env_id, script)
    original = train(cfg.resolve(), teacher=t, on_episode=t.on_episode, render_mode="rgb_array")
    session = Session(participant="P03", config=config_to_dict(cfg), act_dim=t.controls.keymap.act_dim,
                      events=t.events, returns=original.train_returns)
    again = Session.from_json(session.to_json())  # through the file format
    replayed, _ = replay_session(again, None)  # no window, no rendering
    assert replayed.train_returns == original.train_returns
    unfed = train(cfg.resolve(), teacher=replay_teacher(Session("x", session.config, session.act_dim)))
    assert unfed.train_returns != original.train_returns  # the feedback mattered: the test can fail


def test_a_session_ended_early_replays_to_the_same_point(window):
    cfg = config(episodes=4, steps=20)
    script = varied_script()
    script[(3, 7)] = [ESC]
    t = teacher_for(window, PENDULUM, script)
    original = train(cfg.resolve(), teacher=t, render_mode="rgb_array")
    assert len(original.records) == 2
    session = Session("P04", config_to_dict(cfg), 1, t.events, original.train_returns, ended_by="esc")
    replayed, _ = replay_session(session, None)
    assert replayed.ended_by == "end of recording" and replayed.train_returns == original.train_returns


def test_cli_replays_a_recorded_run_from_the_store_and_from_a_file(window, shared_store, tmp_path, capsys):
    store = shared_store
    tracker = MlflowTracker(store, "human-replay")
    outcome, = run_session(config(agent="ddpg", episodes=2, steps=20), "P05", plan_session("none", 1, 3, 2),
                           window, Controls(keymap_for(PENDULUM, 1), fps=1000), tracker,
                           teacher_cls=scripted(varied_script()))
    proc = run_cli("teach", "--replay", outcome.run_id, "--tracking-uri", store, "--experiment", "human-replay",
                   cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "returns identical to the recording" in proc.stderr
    client = MlflowClient(store)
    replays = client.search_runs([tracker.experiment_id], "tags.teacher = 'replay'")
    assert len(replays) == 1 and replays[0].data.tags["replay_of"] == outcome.run_id
    history = [m.value for m in sorted(client.get_metric_history(replays[0].info.run_id, "train/return"),
                                       key=lambda m: m.step)]
    assert history == outcome.result.train_returns
    # watched in the window (--show): a keyboard thread presses Space when the window is up
    from ppmp.cli import main

    window.close()

    def press_space() -> None:
        deadline = time.monotonic() + 60
        while pygame.display.get_surface() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        pygame.event.post(SPACE)

    keyboard = threading.Thread(target=press_space)
    keyboard.start()
    rc = main(["teach", "--replay", outcome.run_id, "--show", "--fps", "1000", "--tracking-uri", store,
               "--experiment", "human-replay"])
    keyboard.join()
    assert rc == 0 and "returns identical to the recording" in capsys.readouterr().err
    # a session file whose returns were tampered with is caught (in-process: the same entry point)

    bad = json.loads(outcome.session.to_json())
    bad["returns"][1] += 1.0
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    rc = main(["teach", "--replay", str(tmp_path / "bad.json"), "--tracking-uri", store,
               "--experiment", "human-replay"])
    err = capsys.readouterr().err
    assert rc == 1 and "DIFFER" in err and "episode 2" in err


# -- the paper protocol ------------------------------------------------------------------------------

def test_plan_paper_protocol_demo_practice_then_recorded_runs():
    phases = plan_session("paper", 4, 10, 20)
    assert [(p.kind, p.episodes, p.tracked) for p in phases] == [
        ("demo", 1, False), ("practice", 20, False)] + [("recorded", 20, True)] * 4
    assert [p.seed for p in phases if p.tracked] == [10, 11, 12, 13]
    assert len({p.seed for p in phases}) == 6  # demo and practice never preview a recorded run
    assert [p.kind for p in plan_session("none", 2, 0, 5)] == ["recorded", "recorded"]


def test_paper_protocol_runs_demo_and_practice_untracked_then_tracks_the_recorded_runs(window, shared_store):
    store = shared_store
    tracker = MlflowTracker(store, "human-paper")
    # Each phase starts paused: Space at its first step. The practice run is cut short with Enter.
    t_cls = scripted({(1, 0): [SPACE], (1, 3): [key(pygame.K_RIGHT)], (2, 2): [ENTER]})
    outcomes = run_session(config(episodes=3, steps=8), "P06", plan_session("paper", 2, 0, 3), window,
                           Controls(keymap_for(PENDULUM, 1), fps=1000), tracker, protocol="paper",
                           teacher_cls=t_cls)
    kinds = [(o.phase.kind, o.run_id is not None, len(o.result.records), o.result.ended_by) for o in outcomes]
    assert kinds == [("demo", False, 1, None), ("practice", False, 1, "skip"),
                     ("recorded", True, 3, None), ("recorded", True, 3, None)]
    demo = outcomes[0].session
    assert demo.events and outcomes[0].result.records[0].feedback_count == len(demo.events)  # the oracle spoke
    client = MlflowClient(store)
    runs = client.search_runs([tracker.experiment_id])
    assert sorted((r.data.tags["run_index"], r.data.tags["seed"], r.data.tags["phase"], r.data.tags["protocol"])
                  for r in runs) == [("1", "0", "recorded", "paper"), ("2", "1", "recorded", "paper")]
    assert {r.info.run_id for r in runs} == {o.run_id for o in outcomes[2:]}


# -- errors ------------------------------------------------------------------------------------------

def _one_line(proc):
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


def main_one_line(capsys, argv) -> str:
    """The real CLI entry point in-process (fast): exit status 2 and exactly one line on stderr."""
    from ppmp.cli import main

    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(err) == 1, err
    return err[0]


TEACH = ["teach", "--agent", "ddpg", "--participant", "P1", "--episodes", "1"]


def test_no_display_is_one_line_and_creates_nothing(tmp_path, capsys, monkeypatch):
    env = {k: v for k, v in os.environ.items() if k not in ("SDL_VIDEODRIVER", "DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run([sys.executable, "-m", "ppmp.cli", *TEACH], cwd=tmp_path,
                          env={**env, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True, timeout=240)
    assert "no display" in _one_line(proc)  # SDL silently falls back to an invisible window: refused
    monkeypatch.chdir(tmp_path)
    pygame.display.quit()
    monkeypatch.setenv("SDL_VIDEODRIVER", "x11")
    monkeypatch.setenv("DISPLAY", "")
    assert "cannot open a window" in main_one_line(capsys, TEACH)
    assert not (tmp_path / "mlflow.db").exists()


def test_missing_pygame_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, "pygame", None)  # what `import pygame` meets when it is not installed
    assert "pygame is not installed" in main_one_line(capsys, TEACH)
    assert not (tmp_path / "mlflow.db").exists()


class _Plain(gym.Env):
    """A continuous-action env with no renderer (and no oracle)."""

    metadata = {"render_modes": []}

    def __init__(self, render_mode=None):
        self.render_mode = render_mode

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {}

    def step(self, action):
        return np.zeros(2, np.float32), 0.0, False, False, {}


class _Drawn(_Plain):
    metadata = {"render_modes": ["rgb_array"]}


gym.register("HumanTestPlain-v0", entry_point=_Plain, max_episode_steps=10)
gym.register("HumanTestDrawn-v0", entry_point=_Drawn, max_episode_steps=10)


@pytest.mark.parametrize("args, message", [
    (["--env", "HumanTestPlain-v0"], "cannot render rgb_array frames"),
    (["--env", "HumanTestDrawn-v0", "--protocol", "paper"], "has none; oracles exist for"),
    (["--participant", "a b"], "--participant must be"),
    (["--participant", ""], "--participant must be"),
    (["--agent", "nope"], "unknown agent 'nope'"),
    (["--fps", "0"], "expected steps per second"),
    (["--protocol", "other"], "invalid choice"),
])
def test_bad_teach_input_is_one_line(capsys, tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    argv = list(TEACH)
    for flag, value in zip(args[::2], args[1::2], strict=True):
        if flag in argv:
            argv[argv.index(flag) + 1] = value
        else:
            argv += [flag, value]
    assert message in main_one_line(capsys, argv)
    assert not (tmp_path / "mlflow.db").exists()


def test_a_bad_session_file_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.json").write_text("{not json")
    assert "not a session file" in main_one_line(capsys, ["teach", "--replay", "s.json"])
    (tmp_path / "s.json").write_text(json.dumps({"format": "ppmp-human-session/1", "participant": "x"}))
    assert "malformed" in main_one_line(capsys, ["teach", "--replay", "s.json"])
    assert not (tmp_path / "mlflow.db").exists()


def test_the_human_kind_is_a_config_not_a_synthetic_teacher():
    cfg = config()
    cfg.validate()
    teacher = cfg.resolved_settings()["teacher"]
    assert teacher["kind"] == "human" and teacher["error_rate"] == 0.0
    with pytest.raises(ValueError, match="interactive"):
        train(cfg.resolve())
    with pytest.raises(ValueError, match="interactive"):
        make_teacher(cfg.filled_teacher(), gym.make(PENDULUM).action_space, np.random.default_rng())


# -- the window --------------------------------------------------------------------------------------

def _save(surface, path: Path) -> None:
    pygame.image.save(surface, str(path))
    if SCREENSHOT_DIR:
        Path(SCREENSHOT_DIR).mkdir(parents=True, exist_ok=True)
        shutil.copy(path, Path(SCREENSHOT_DIR) / path.name)


def test_screenshot_shows_the_state_the_feedback_and_the_key_map(tmp_path):
    pygame.font.init()
    fonts = Fonts()
    env = gym.make(LANDER, render_mode="rgb_array")
    env.reset(seed=1)
    for k in range(45):  # fall into view, firing the engines on the way (their particles show)
        env.step(np.array([0.8 if k > 30 else -1.0, 0.9 if k > 38 else 0.0], np.float32))
    km = keymap_for(LANDER, 2)
    view = View(km, title="Recorded run 2 / 4", subtitle=f"participant P01 · ppmp · {LANDER}", episode=3,
                episodes=20, step=57, episode_return=-42.5, h=np.array([1.0, -1.0]), given=13, last_return=-112.3,
                last_rate=0.18, last_eval=-80.0, fps=20)
    surface = pygame.Surface(WINDOW_SIZE)
    compose(surface, env.render(), view, fonts)
    _save(surface, tmp_path / "teach-lunarlander.png")
    shot = pygame.surfarray.array3d(pygame.image.load(str(tmp_path / "teach-lunarlander.png"))).swapaxes(0, 1)
    assert shot.shape == (WINDOW_SIZE[1], WINDOW_SIZE[0], 3)
    panel = shot[:, 600:]

    def filled(colour):  # pixels of a filled feedback cell
        return int(np.all(np.abs(panel.astype(int) - colour) < 3, axis=-1).sum())

    # +1 main engine, -1 lateral: one filled cell each (a cell is 132 x 38; outlines and labels stay < 2500)
    assert filled(PLUS_COLOUR) > 4500 and filled(MINUS_COLOUR) > 4500
    # contrast: the text is near white on a near-black panel
    light = np.all(panel > 225, axis=-1).sum()
    dark = np.all(panel < 40, axis=-1).sum()
    assert light > 3000 and dark > panel.shape[0] * panel.shape[1] * 0.5

    view.h, view.paused, view.message = None, True, "Space: start recorded run 2 of 4"
    compose(surface, env.render(), view, fonts)
    _save(surface, tmp_path / "teach-paused.png")
    no_h = pygame.surfarray.array3d(surface).swapaxes(0, 1)[:, 600:]
    assert int(np.all(np.abs(no_h.astype(int) - PLUS_COLOUR) < 3, axis=-1).sum()) < 2500  # no cell filled
    env.close()


def test_ppmp_teach_end_to_end_in_process(shared_store, capsys, tmp_path, monkeypatch):
    """The real command: a keyboard thread presses Space once the window is up; the run is tracked."""
    from ppmp.cli import main

    monkeypatch.chdir(tmp_path)

    def participant() -> None:
        deadline = time.monotonic() + 60
        while pygame.display.get_surface() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        pygame.event.post(key(pygame.K_RIGHT))
        pygame.event.post(SPACE)

    keyboard = threading.Thread(target=participant)
    keyboard.start()
    rc = main([*TEACH[:-1], "2", "--fps", "1000", "--max-episode-steps", "15", "--eval-every", "1",
               "--set", "hidden=[16,16]", "--tracking-uri", shared_store, "--experiment", "human-cli"])
    keyboard.join()
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "1 of 1 recorded runs kept in experiment 'human-cli'" in err
    client = MlflowClient(shared_store)
    run, = client.search_runs([client.get_experiment_by_name("human-cli").experiment_id])
    assert run.info.status == "FINISHED" and run.data.tags["teacher"] == "human"
    assert run.data.tags["participant"] == "P1" and run.data.params["teacher.kind"] == "human"
    assert [m.value for m in client.get_metric_history(run.info.run_id, "feedback/rate")] == [1.0, 1.0]
    assert len(client.get_metric_history(run.info.run_id, "eval/return")) == 2
    assert pygame.display.get_surface() is None  # the window was closed
