"""The authors' oracles: the trained networks of janscholten/ppmp (``oracles/``, MIT) as experts.

studies/derive/authors_oracles.py converted their TF1 SavedModels once into ``authors_oracles/<env>.npz`` (with
the licence and a manifest of sha256s). Each is the authors' DDPG actor: state -> 400 -> batch normalisation ->
ReLU -> 300 -> batch normalisation -> ReLU -> heads x action dim, tanh, scaled by the action bound and clipped;
the expert is the mean over the heads, as the authors' ``Oracle.predict``. Their batch normalisation was saved in
inference mode (``is_training`` False), so it uses the moving statistics: the network is a fixed function.

The networks were trained in the authors' envs (Pendulum-v0, gym's LunarLanderContinuous-v2 before gym 0.10.6);
they are offered for today's envs too, fed the observation as the env gives it.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np

from harness.teachers.experts import Expert

WEIGHTS = Path(__file__).with_name("authors_oracles")
#: The authors' SavedModel, by the env id it teaches here.
AUTHORS_MODELS: dict[str, str] = {
    "Pendulum-v1": "Pendulum-v0",
    "MountainCarContinuous-v0": "MountainCarContinuous-v0",
    "LunarLanderContinuous-v3": "LunarLanderContinuous-v2",
    "LunarLanderContinuousAuthors-v2": "LunarLanderContinuous-v2",
}


class AuthorsOracle:
    """One of the authors' oracle networks as an expert: obs -> action (float32), in float64 arithmetic."""

    def __init__(self, weights: dict[str, np.ndarray], act_dim: int) -> None:
        self.act_dim = act_dim
        """Action dimensions; the last layer holds ``heads`` blocks of this many outputs."""
        w = {k: np.asarray(v, np.float64) for k, v in weights.items()}
        self._layers = []
        for fc, bn in (("fc0", "bn0"), ("fc1", "bn1")):
            # tf.nn.batch_normalization in inference: x * g + (beta - mean * g), g = gamma / sqrt(var + eps)
            scale = w[f"{bn}.gamma"] / np.sqrt(w[f"{bn}.moving_variance"] + w[f"{bn}.epsilon"])
            self._layers.append((w[f"{fc}.W"], w[f"{fc}.b"], scale, w[f"{bn}.beta"] - w[f"{bn}.moving_mean"] * scale))
        self._out = (w["out.W"], w["out.b"])
        self._bound, self._low, self._high = w["bound"], w["clip_low"], w["clip_high"]
        self.heads = int(weights["heads"])
        """How many heads the network has (the authors' LunarLander oracle: 10; Pendulum, MountainCar: 1)."""
        if self._out[0].shape[1] != self.heads * act_dim:
            raise ValueError(f"the last layer has {self._out[0].shape[1]} outputs; expected {self.heads} heads x "
                             f"{act_dim} action dimensions")

    def heads_of(self, obs: np.ndarray) -> np.ndarray:
        """Every head's action, shape (..., heads, act_dim): the graph's ``clip_by_value:0``, split by head."""
        x = np.asarray(obs, np.float64)
        for weight, bias, scale, shift in self._layers:
            x = np.maximum((x @ weight + bias) * scale + shift, 0.0)
        out = np.clip(np.tanh(x @ self._out[0] + self._out[1]) * self._bound, self._low, self._high)
        return out.reshape(*out.shape[:-1], self.heads, self.act_dim)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.heads_of(obs).mean(axis=-2).astype(np.float32)


def manifest() -> dict:
    """The conversion's record: source repository and commit, licence, sha256 of every file."""
    return json.loads((WEIGHTS / "manifest.json").read_text())


@functools.cache
def authors_expert(env_id: str) -> Expert:
    """The authors' oracle network for ``env_id`` (one of AUTHORS_MODELS), loaded once per process."""
    from harness.envs import action_dim  # gymnasium: only when an authors' expert is built

    model = AUTHORS_MODELS[env_id]
    with np.load(WEIGHTS / f"{model}.npz") as data:
        weights = {k: data[k] for k in data.files}
    return AuthorsOracle(weights, action_dim(env_id))
