"""Convert the authors' oracle networks (janscholten/ppmp ``oracles/<env>/``, TF1 SavedModels) into weight files.

Run once, in a throwaway venv with TensorFlow (the project does not depend on it)::

    python3.11 -m venv /tmp/tfvenv && /tmp/tfvenv/bin/pip install tensorflow-cpu numpy
    /tmp/tfvenv/bin/python studies/derive/authors_oracles.py --source <a checkout of janscholten/ppmp> \
        --commit <its commit>

It writes, for each env, ``harness/teachers/authors_oracles/<env>.npz`` (the actor's fully connected and batch
normalisation parameters, float32 as saved), ``manifest.json`` (the source commit and the sha256 of every source
and written file) and ``LICENSE`` (the repository's MIT notice, which must travel with the weights); and
``tests/data/authors_oracles_tf.npz``: states and TensorFlow's own ``predict`` for them (the mean over the heads of
``clip_by_value:0`` fed at ``InputData/X:0``, as the authors' ``Oracle.predict``), which
tests/test_authors_oracles.py holds the converted networks against.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "harness" / "teachers" / "authors_oracles"
FIXTURE = ROOT / "tests" / "data" / "authors_oracles_tf.npz"
REPO = "janscholten/ppmp"
#: The authors' SavedModel folders, by the env id each was trained in.
ENVS = ("Pendulum-v0", "MountainCarContinuous-v0", "LunarLanderContinuous-v2")
#: The actor that ``clip_by_value:0`` reads (the first actor built; the target actor and critics follow it).
LAYERS = (("fc0", "FullyConnected"), ("bn0", "BatchNormalization"), ("fc1", "FullyConnected_1"),
          ("bn1", "BatchNormalization_1"), ("out", "FullyConnected_2"))
#: Action dimensions (the last layer holds heads x this many outputs, head j at columns j*dim .. j*dim + dim - 1).
ACT_DIM = {"Pendulum-v0": 1, "MountainCarContinuous-v0": 1, "LunarLanderContinuous-v2": 2}


def fixture_states(env: str, rng: np.random.Generator, n: int = 256) -> np.ndarray:
    """States to hold the conversion against: the ranges the envs visit (the oracles' actions there are mostly
    not saturated), and a quarter from a wider box (saturated heads, the clip)."""
    u = rng.uniform(-1.0, 1.0, size=(n, {"Pendulum-v0": 2, "MountainCarContinuous-v0": 2}.get(env, 8)))
    if env == "Pendulum-v0":  # (cos theta, sin theta, theta dot)
        theta = np.pi * u[:, 0]
        states = np.stack([np.cos(theta), np.sin(theta), 8.0 * u[:, 1]], axis=1)
    elif env == "MountainCarContinuous-v0":  # position in [-1.2, 0.6], velocity in [-0.07, 0.07]
        states = np.stack([-0.3 + 0.9 * u[:, 0], 0.07 * u[:, 1]], axis=1)
    else:  # x, y, vx, vy, angle, angular velocity, two leg contacts (0 or 1)
        states = u * np.array([0.3, 0.5, 0.6, 0.7, 0.3, 0.5, 1, 1]) + np.array([0, 0.5, 0, 0, 0, 0, 0, 0])
        states[:, 6:8] = (u[:, 6:8] > 0.6).astype(np.float64)
    states[: n // 4] *= 3.0  # the wider box
    return states.astype(np.float32)


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def convert(tf: Any, folder: Path, rng: np.random.Generator) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """One SavedModel -> (weights, fixture states, TensorFlow's predict of them)."""
    graph = tf.Graph()
    with graph.as_default():
        sess = tf.compat.v1.Session(graph=graph)
        tf.compat.v1.saved_model.loader.load(sess, ["serve"], str(folder))
        if sess.run("is_training:0"):
            raise SystemExit(f"{folder}: is_training is set; batch normalisation would use batch statistics")
        weights: dict[str, Any] = {}
        for key, scope in LAYERS:
            names = ("W", "b") if key.startswith(("fc", "out")) else ("gamma", "beta", "moving_mean",
                                                                       "moving_variance")
            for name in names:
                weights[f"{key}.{name}"] = sess.run(f"{scope}/{name}:0")
        for key in ("bn0", "bn1"):
            scope = dict(LAYERS)[key]
            weights[f"{key}.epsilon"] = np.asarray(sess.run(f"{scope}/batchnorm/add/y:0"), np.float32)
        weights["bound"] = sess.run("Mul/y:0")
        weights["clip_low"] = sess.run("clip_by_value/y:0")
        weights["clip_high"] = sess.run("clip_by_value/Minimum/y:0")
        states = fixture_states(folder.name, rng)
        if states.shape[1] != weights["fc0.W"].shape[0]:
            raise SystemExit(f"{folder}: the network takes {weights['fc0.W'].shape[0]} inputs, not {states.shape[1]}")
        heads = sess.run("clip_by_value:0", feed_dict={"InputData/X:0": states})
        sess.close()
    k = heads.shape[1] // ACT_DIM[folder.name]
    predict = np.array(np.hsplit(heads, k)).mean(0)  # Oracle.predict: the mean over the k heads
    weights["heads"] = np.asarray(k, np.int64)
    return weights, states, predict


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", type=Path, required=True, help="a checkout of janscholten/ppmp")
    parser.add_argument("--commit", required=True, help="the checkout's commit (40 hex digits)")
    args = parser.parse_args()
    import tensorflow as tf  # type: ignore[import-untyped]  # only this script needs TensorFlow, in its venv

    tf.compat.v1.disable_eager_execution()
    OUT.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(20190101)
    fixture: dict[str, Any] = {}
    manifest: dict[str, object] = {"source": f"https://github.com/{REPO}", "commit": args.commit,
                                   "license": "MIT, Copyright (c) 2019 Jan Scholten (LICENSE beside this file)",
                                   "tensorflow": tf.__version__, "envs": {}}
    for env in ENVS:
        folder = args.source / "oracles" / env
        weights, states, predict = convert(tf, folder, rng)
        target = OUT / f"{env}.npz"
        np.savez(target, **weights)
        fixture[f"{env}/states"] = states
        fixture[f"{env}/predict"] = predict
        sources = sorted(p for p in folder.rglob("*") if p.is_file())
        manifest["envs"][env] = {  # type: ignore[index]
            "file": target.name, "sha256": sha256(target), "heads": int(weights["heads"]),
            "sources": {str(p.relative_to(args.source)): sha256(p) for p in sources}}
    shutil.copyfile(args.source / "LICENSE.md", OUT / "LICENSE")
    (OUT / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(FIXTURE, **fixture)


if __name__ == "__main__":
    main()
