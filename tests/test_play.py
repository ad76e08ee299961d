"""``ppmp play``: checkpoints back into fresh agents (every agent), greedy episodes, videos, one-line errors,
and the logged video in the MLflow UI's artifact view (a real server, headless Chromium)."""

from __future__ import annotations

import dataclasses
import os
import re
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents import make_agent
from agents.base import Transition
from agents.registry import agent_names, get_entry
from harness.checkpoint import CheckpointError, read_checkpoint, rebuild_agent
from harness.config import RunConfig
from harness.envs import make_env
from harness.loop import run_tags, train
from harness.tools.video import VideoWriter
from harness.tracking import MlflowTracker
from ppmp.cli import main
from tests.sockets import descendants, listening, not_loopback

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

PENDULUM = "Pendulum-v1"
OBS = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
ACT = gym.spaces.Box(np.array([-2.0, -1.0], np.float32), np.array([2.0, 1.0], np.float32))
EXPERIMENT = "play"
STEPS = 30


def tiny(name: str) -> dict:
    """Tiny networks and early updates, for the fields the agent has."""
    fields = {f.name for f in dataclasses.fields(get_entry(name).cls.config_cls)}
    wanted = {"hidden": (8, 8), "batch_size": 8, "learning_starts": 8, "heads": 3, "n_p": 20, "n_q": 60,
              "replay_every": 1}
    return {k: v for k, v in wanted.items() if k in fields}


def trained_agent(name: str, seed: int = 0, steps: int = 300):
    """An agent after a few hundred random transitions (random feedback too) and as many updates."""
    agent = make_agent(name, OBS, ACT, rng=np.random.default_rng(seed), **tiny(name))
    rng = np.random.default_rng(100 + seed)
    obs = rng.uniform(-1, 1, 3).astype(np.float32)
    agent.reset_episode()
    for k in range(steps):
        proposal = agent.propose(obs)
        h = rng.integers(-1, 2, 2).astype(np.float32) if rng.random() < 0.5 else None
        action = agent.correct(proposal, h)
        nxt = rng.uniform(-1, 1, 3).astype(np.float32)
        agent.observe(Transition(obs, action, float(rng.normal()), nxt, k % 50 == 49, False, h, proposal))
        agent.update()
        obs = nxt
    return agent


# -- checkpoint round trip, every registered agent -----------------------------------------------------

@pytest.mark.parametrize("name", agent_names())
def test_a_checkpoint_loaded_into_a_fresh_agent_acts_exactly_as_the_one_that_saved_it(name, tmp_path):
    agent = trained_agent(name)
    init = make_agent(name, OBS, ACT, rng=np.random.default_rng(0), **tiny(name))
    states = np.random.default_rng(7).uniform(-1, 1, (20, 3)).astype(np.float32)
    acts = np.stack([agent.act_greedy(s) for s in states])
    assert not np.allclose(acts, np.stack([init.act_greedy(s) for s in states]))  # it learned something

    path = tmp_path / "checkpoint.pt"
    config = RunConfig(PENDULUM, name, agent_overrides=tiny(name)).resolved_settings()
    torch.save({"agent": name, "config": config, "state": agent.state_dict(include_optimizers=False)}, path)
    ckpt = read_checkpoint(path)  # weights_only=True
    other = rebuild_agent(ckpt, OBS, ACT, seed=99)
    fresh = make_agent(name, OBS, ACT, rng=np.random.default_rng(99), **tiny(name))
    assert not np.allclose(np.stack([fresh.act_greedy(s) for s in states]), acts)
    np.testing.assert_array_equal(np.stack([other.act_greedy(s) for s in states]), acts)


def test_a_checkpoint_that_would_run_code_is_refused_and_runs_nothing(tmp_path):
    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return os.makedirs, (str(marker),)

    path = tmp_path / "checkpoint.pt"
    torch.save({"agent": "ddpg", "config": {"env": PENDULUM, "agent": {}}, "state": {"x": Payload()}}, path)
    with pytest.raises(CheckpointError,
                       match=r"holds a reference to os\.makedirs; refused \(checkpoints load with weights_only=True"):
        read_checkpoint(path)
    assert not marker.exists()


def test_a_field_missing_from_an_older_checkpoint_takes_the_default(tmp_path):
    agent = trained_agent("ddpg", steps=40)
    config = RunConfig(PENDULUM, "ddpg", agent_overrides=tiny("ddpg")).resolved_settings()
    del config["agent"]["tau"]
    path = tmp_path / "checkpoint.pt"
    torch.save({"agent": "ddpg", "config": config, "state": agent.state_dict(include_optimizers=False)}, path)
    rebuilt = rebuild_agent(read_checkpoint(path), OBS, ACT)
    assert rebuilt.config.tau == get_entry("ddpg").cls.config_cls().tau
    s = np.full(3, 0.2, np.float32)
    np.testing.assert_array_equal(rebuilt.act_greedy(s), agent.act_greedy(s))


def test_video_writer_writes_every_frame_to_mp4_and_gif(tmp_path):
    import imageio.v2 as imageio
    import imageio.v3 as iio

    frames = [np.full((40, 61, 3), 8 * i, np.uint8) for i in range(12)]  # an odd width: padded for yuv420p
    for suffix in (".mp4", ".gif"):
        with VideoWriter(tmp_path / f"v{suffix}", fps=30) as w:
            for f in frames:
                w.append(f)
        assert w.frames == 12
    with imageio.get_reader(tmp_path / "v.mp4") as r:
        back = [f for f in r]
        assert r.get_meta_data()["fps"] == 30.0
    assert len(back) == 12 and back[0].shape == (40, 62, 3)
    assert abs(float(back[-1].mean()) - 88) < 3 and abs(float(back[0].mean()) - 0) < 3
    gif = iio.imread(tmp_path / "v.gif", index=None)
    assert gif.shape[:3] == (12, 40, 61) and gif[5, ..., :3].mean() == pytest.approx(40, abs=1)


# -- ppmp play on a real store --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def store(tmp_path_factory, new_store):
    """A store with one finished tiny PPMP run (with its checkpoint) and the trained agent."""
    root = tmp_path_factory.mktemp("play-store")
    uri = new_store(root / "mlflow.db")
    tracker = MlflowTracker(uri, EXPERIMENT)
    config = RunConfig(PENDULUM, "ppmp", seed=3, episodes=2, eval_every=0, max_episode_steps=STEPS,
                       agent_overrides=tiny("ppmp"))
    with tracker.run("ppmp tiny") as run:
        result = train(config.resolve(), run)
    return {"uri": uri, "root": root, "run_id": run.run_id, "agent": result.agent, "tracker": tracker,
            "config": config}


def play_cli(capsys, *args: str) -> tuple[int, str, str]:
    status = main(["play", *args])
    out = capsys.readouterr()
    return status, out.out, out.err


def test_play_prints_the_greedy_returns_of_the_trained_agent(store, capsys):
    status, out, err = play_cli(capsys, store["run_id"], "--tracking-uri", store["uri"], "--episodes", "2",
                                "--seed", "5")
    assert status == 0, err
    env = make_env(PENDULUM)
    want = []
    for s in (5, 6):  # what the agent that trained would do from the same start states, with the run's cap
        obs, _ = env.reset(seed=s)
        total = 0.0
        for _ in range(STEPS):
            obs, r, term, trunc, _ = env.step(store["agent"].act_greedy(obs))
            total += float(r)
        want.append(total)
    lines = out.splitlines()
    assert lines[:2] == [f"episode reset seed {s}: return {w:.2f}" for s, w in zip((5, 6), want, strict=True)]
    assert lines[2] == f"mean return over 2 episodes: {np.mean(want):.2f}"
    assert "Downloading" not in err and "XDG_RUNTIME_DIR" not in err


def test_play_writes_a_gif_of_every_step(store, capsys, tmp_path):
    import imageio.v3 as iio

    gif = tmp_path / "pendulum.gif"
    status, _, err = play_cli(capsys, store["run_id"], "--tracking-uri", store["uri"], "--episodes", "2",
                              "--video", str(gif))
    assert status == 0, err
    frames = iio.imread(gif, index=None)
    assert frames.shape[:3] == (2 * (STEPS + 1), 500, 500)  # each episode: its start and every step
    assert not np.array_equal(frames[0], frames[STEPS])  # the pendulum moved
    assert f"video: {gif} ({2 * (STEPS + 1)} frames)" in err


def test_play_log_attaches_the_mp4_to_the_run(store, capsys, tmp_path):
    import imageio.v2 as imageio

    video = tmp_path / "greedy.mp4"
    status, _, err = play_cli(capsys, store["run_id"], "--tracking-uri", store["uri"], "--video", str(video),
                              "--episodes", "1", "--log")
    assert status == 0, err
    client = store["tracker"].client
    listed = [f.path for f in client.list_artifacts(store["run_id"], "videos")]
    assert listed == ["videos/greedy.mp4"]
    local = client.download_artifacts(store["run_id"], "videos/greedy.mp4", str(tmp_path / "back"))
    with imageio.get_reader(local) as r:
        assert sum(1 for _ in r) == STEPS + 1
    assert f"logged on run {store['run_id']} as videos/greedy.mp4" in err


def _crafted_run(store, name: str, agent_name: str, env_id: str, checkpoint: dict | bytes | None) -> str:
    """A run with the tags of ``agent_name`` on ``env_id`` whose checkpoint.pt is ``checkpoint`` (or none)."""
    tracker = store["tracker"]
    run = tracker.start_run(name, run_tags(RunConfig(env_id, agent_name).resolve(check_machine=False)))
    if checkpoint is not None:
        path = store["root"] / name / "checkpoint.pt"
        path.parent.mkdir()
        if isinstance(checkpoint, bytes):
            path.write_bytes(checkpoint)
        else:
            torch.save(checkpoint, path)
        run.log_file(path)
    run.end()
    return run.run_id


def _tagged_run(store, name: str, tags: dict[str, str]) -> str:
    """A run that trained nothing (a grid's parent, a report, a trial), as the store holds one."""
    run = store["tracker"].start_run(name, tags)
    run.end()
    return run.run_id


def _checkpoint(agent: str, env_id: str, state_env: str | None = None, extra: dict | None = None) -> dict:
    """What harness.loop saves for ``agent`` on ``env_id``; the weights may come from ``state_env``'s shapes."""
    env = make_env(state_env or env_id)
    a = make_agent(agent, env.observation_space, env.action_space, seed=0, **tiny(agent))
    config = RunConfig(env_id, agent, agent_overrides=tiny(agent)).resolved_settings()
    config["agent"].update(extra or {})
    return {"agent": agent, "config": config, "state": a.state_dict(include_optimizers=False)}


@pytest.mark.parametrize("case, message", [
    ("unknown", r"no run 'f00' in sqlite:///"),
    ("none", r"run \w+ \(FINISHED\) has no checkpoint\.pt among its artifacts: it ran with checkpoint: false"),
    ("agent", r"run \w+ is agent ppmp but its checkpoint\.pt is for agent ddpg$"),
    ("env", r"run \w+ is env Pendulum-v1 but its checkpoint\.pt is for env MountainCarContinuous-v0$"),
    ("shapes", r"run \w+'s checkpoint\.pt does not fit a ddpg on Pendulum-v1 \(obs \(3,\), actions \(1,\)\): "
               r"actor\.\S+ has shape \(8, 2\), expected \(8, 3\)"),
    ("field", r"ddpg config field\(s\) noise_schedule unknown to this version of ppmp \(the checkpoint was made by a "
              r"newer or older version\)"),
    ("garbage", r"run \w+'s checkpoint\.pt is not a torch checkpoint"),
    ("grid", r"run \w+ is the parent run of the grid studies/quick\.yaml, which trained nothing itself: play one of "
             r"its cells, its child runs"),
    ("report", r"run \w+ is a ppmp report run \(figures and tables\), which trained nothing: play one of the runs"),
    ("trial", r"run \w+ is trial 3 of the Optuna study 'sens', which trained nothing itself: its seeds are its "
              r"child runs"),
])
def test_what_cannot_be_played_is_one_line(store, capsys, case, message):
    run_id = {
        "unknown": lambda: "f00",
        "none": lambda: _crafted_run(store, "none", "ddpg", PENDULUM, None),
        "agent": lambda: _crafted_run(store, "agent", "ppmp", PENDULUM, _checkpoint("ddpg", PENDULUM)),
        "env": lambda: _crafted_run(store, "env", "ddpg", PENDULUM,
                                    _checkpoint("ddpg", "MountainCarContinuous-v0")),
        "shapes": lambda: _crafted_run(store, "shapes", "ddpg", PENDULUM,
                                       _checkpoint("ddpg", PENDULUM, state_env="MountainCarContinuous-v0")),
        "field": lambda: _crafted_run(store, "field", "ddpg", PENDULUM,
                                      _checkpoint("ddpg", PENDULUM, extra={"noise_schedule": "cosine"})),
        "garbage": lambda: _crafted_run(store, "garbage", "ddpg", PENDULUM, b"not a checkpoint"),
        "grid": lambda: _tagged_run(store, "grid quick.yaml", {"grid_file": "studies/quick.yaml", "cells_total": "14"}),
        "report": lambda: _tagged_run(store, "report", {"ppmp.kind": "report"}),
        "trial": lambda: _tagged_run(store, "trial 3", {"ppmp.kind": "trial", "optuna.study": "sens",
                                                         "optuna.trial": "3"}),
    }[case]()
    runs_before = len(store["tracker"].client.search_runs([store["tracker"].experiment_id]))
    status, out, err = play_cli(capsys, run_id, "--tracking-uri", store["uri"])
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert status == 2 and out == "" and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("ppmp play: error: ") and re.search(message, lines[0]), lines[0]
    assert len(store["tracker"].client.search_runs([store["tracker"].experiment_id])) == runs_before


@pytest.mark.parametrize("args, message", [
    (["--video", "clip.avi"], "--video expects a file ending in .mp4 or .gif, got 'clip.avi'"),
    (["--video", "/no/such/folder/clip.gif"],
     "--video /no/such/folder/clip.gif: folder /no/such/folder does not exist"),
    (["--episodes", "0"], "argument --episodes: expected a positive integer, got 0"),
])
def test_bad_arguments_are_one_line(store, capsys, args, message):
    try:
        status, _, err = play_cli(capsys, store["run_id"], "--tracking-uri", store["uri"], *args)
    except SystemExit as exc:  # argparse's own errors
        status, err = exc.code, capsys.readouterr().err
    assert status == 2 and len(err.strip().splitlines()) == 1 and message in err, err


def test_a_store_that_does_not_exist_is_one_line(tmp_path, capsys):
    status, _, err = play_cli(capsys, "abc", "--tracking-uri", f"sqlite:///{tmp_path / 'none.db'}")
    assert status == 2 and f"no tracking store at sqlite:///{tmp_path / 'none.db'}" in err
    assert not (tmp_path / "none.db").exists()


# -- the logged video in the MLflow UI -----------------------------------------------------------------

def test_the_logged_video_shows_in_the_ui_artifact_view(store, capsys, tmp_path):
    from harness.tools.ui import WORKFLOW, UiConfig, UiServer, free_port
    from tests.browser import Chromium, require

    require()
    video = tmp_path / "ui-check.mp4"
    status, _, err = play_cli(capsys, store["run_id"], "--tracking-uri", store["uri"], "--video", str(video),
                              "--episodes", "1", "--log")
    assert status == 0, err
    config = UiConfig(store["uri"], port=free_port())
    with UiServer(config, tmp_path / "ui.log") as server, Chromium(width=1400, height=900) as browser:
        server.wait_ready()
        if sys.platform.startswith("linux"):  # the server binds loopback only (its default host)
            assert server.pgid is not None and not_loopback(listening(descendants(server.pgid))) == []
        exp_id = store["tracker"].experiment_id
        browser.goto(f"{config.base_url}/#/experiments/{exp_id}/runs/{store['run_id']}/artifacts/videos/"
                     f"ui-check.mp4?{WORKFLOW}")
        # the artifact tree: the videos folder, opened, with the file beside the run's other artifacts
        browser.wait_for_text("checkpoint.pt", "config.yaml", "videos", "ui-check.mp4", timeout=90)
        # and the viewer plays it: Chromium decodes the file (a blob the UI fetched) to the env's frames
        probe = ("(() => { const v = document.querySelector('video');"
                 " return v && v.readyState >= 1 ? [v.videoWidth, v.videoHeight, v.duration] : null; })()")
        deadline = time.monotonic() + 30
        while (meta := browser.evaluate(probe)) is None:
            assert time.monotonic() < deadline, "no playable <video> in the artifact view"
            time.sleep(0.5)
        assert meta[:2] == [500, 500] and meta[2] == pytest.approx((STEPS + 1) / 30, abs=0.05)
        browser.screenshot(Path(os.environ.get("PPMP_UI_SCREENSHOTS", tmp_path)) / "ui-video.png")
