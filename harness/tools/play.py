"""Watch a trained policy: a run's ``checkpoint.pt`` back into a fresh agent (harness/checkpoint.py), greedy
episodes, a video."""

from __future__ import annotations

import importlib
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np

from agents import Agent
from harness import names
from harness.checkpoint import CHECKPOINT, Checkpoint, CheckpointError, read_checkpoint

#: Where ``--log`` puts videos among a run's artifacts.
VIDEO_ARTIFACT_PATH = "videos"


class PlayError(CheckpointError):
    """A run that cannot be played (no such run, no checkpoint, a module its grid imported that does not
    import here); the message names what and what was expected."""


def play(agent: Agent, env: gym.Env, seeds: Sequence[int], max_steps: int | None = None,
         on_frame: Callable[[np.ndarray], None] | None = None) -> list[float]:
    """Greedy episodes from ``env.reset(seed=s)`` for each seed; their returns.

    With ``on_frame`` (an ``rgb_array`` env) every frame goes to it: the start
    state and the state after each step.
    """
    returns = []
    for s in seeds:
        obs, _ = env.reset(seed=int(s))
        if on_frame is not None:
            on_frame(env.render())
        total, k = 0.0, 0
        while True:
            obs, r, term, trunc, _ = env.step(agent.act_greedy(obs))
            total += float(r)
            k += 1
            if on_frame is not None:
                on_frame(env.render())
            if term or trunc or (max_steps is not None and k >= max_steps):
                break
        returns.append(total)
    return returns


# -- runs in an MLflow store ---------------------------------------------------------------------

def run_checkpoint(client, run_id: str, uri: str) -> Checkpoint:
    """The checkpoint of ``run_id``, checked against the run's own agent and env tags."""
    from mlflow.exceptions import MlflowException  # MLflow (seconds to import): play() needs none

    try:
        run = client.get_run(run_id)
    except MlflowException:
        raise PlayError(f"no run {run_id!r} in {uri}") from None
    for module in filter(None, run.data.tags.get(names.IMPORTS, "").split(",")):  # the grid's own agents, envs
        try:
            importlib.import_module(module)
        except Exception as exc:
            raise PlayError(f"run {run_id} needs module {module!r} (its grid's imports), which does not import "
                            f"here ({type(exc).__name__}: {exc}); put it on the Python path") from None
    artifacts = {f.path for f in client.list_artifacts(run_id)}
    if CHECKPOINT not in artifacts:
        what = not_a_training_run(run.data.tags)
        if what is not None:
            raise PlayError(f"run {run_id} is {what}")
        raise PlayError(f"run {run_id} ({run.info.status}) has no {CHECKPOINT} among its artifacts: it ran "
                        "with checkpoint: false, or ended before saving one")
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")  # one file: no progress bar on stderr
    with tempfile.TemporaryDirectory() as tmp:
        path = client.download_artifacts(run_id, CHECKPOINT, tmp)
        ckpt = read_checkpoint(Path(path), source=f"run {run_id}'s {CHECKPOINT}")
    tags = run.data.tags
    for what, want, have in (("agent", tags.get(names.AGENT), ckpt.agent), ("env", tags.get(names.ENV), ckpt.env_id)):
        if want is not None and want != have:
            raise PlayError(f"run {run_id} is {what} {want} but its {CHECKPOINT} is for {what} {have}")
    return ckpt


def not_a_training_run(tags: dict[str, str]) -> str | None:
    """What a run that trained nothing is, by its tags, and where its policies are (None: a training run)."""
    kind, study = names.run_kind(tags), tags.get(names.OPTUNA_STUDY, "?")
    seeds_save = "they save a checkpoint where the study file sets run.checkpoint: true"
    if names.GRID_FILE in tags:
        return (f"the parent run of the grid {tags[names.GRID_FILE]}, which trained nothing itself: play one of its "
                "cells, its child runs (ppmp ui shows them under it)")
    if kind == names.KIND_REPORT:
        return "a ppmp report run (figures and tables), which trained nothing: play one of the runs it reports on"
    if kind == names.KIND_STUDY:
        return (f"the run of the Optuna study {study!r}, which trained nothing itself: its trials' seeds are the "
                f"training runs ({seeds_save})")
    if kind == names.KIND_TRIAL:
        return (f"trial {tags.get(names.OPTUNA_TRIAL, '?')} of the Optuna study {study!r}, which trained nothing "
                f"itself: its seeds are its child runs ({seeds_save})")
    return None


def log_video(client, run_id: str, path: Path) -> str:
    """Attach a video to the run (artifact ``videos/<name>``); the artifact path."""
    client.log_artifact(run_id, str(path), VIDEO_ARTIFACT_PATH)
    return f"{VIDEO_ARTIFACT_PATH}/{Path(path).name}"
