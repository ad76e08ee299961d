"""PPMP: Predictive Probabilistic Merging of Policies (Algorithm 1), and its ablation PMP.

Per step: a_p = pi_j(s) + OU noise (head j drawn per episode); a_hat_c =
P(s) + N(0, sigma); a_Q = the Q-filter's choice between them; with feedback
h the Selector moves a_Q by (G diag(c_s) + 1 c_o^T) h and (s, a) goes into
B_c. The predictor stays in standby during the first N_P uncorrected
samples; from then on a_hat_c is used, and from N_Q samples on the Q-filter
picks whichever of a_p and a_hat_c the critic values more. PMP is the same
code path with ``use_predictor=False``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents.actor_critic import ActorCriticAgent, ActorCriticConfig
from agents.autograd import AutogradRegression
from agents.base import Proposal, Transition
from agents.compute import Compute
from agents.fused import Precision, RegressionLearner
from agents.networks import Predictor, make_generator
from agents.replay import ReplayBuffer
from agents.selector import OffsetMode, corrected, correction_matrix, policy_covariance, selector_gain

STANDBY, PREDICTOR, Q_FILTER = "standby", "predictor", "q_filter"
#: G counts as collapsed when every diagonal entry is below this: Sigma_p < 1e-11 with Sigma_hh = 1e-8,
#: the K target heads agreeing to about 3e-6 (normalised units), which in practice means saturated heads.
COLLAPSE_EPSILON = 1e-3
PREDICTOR_NOISE = ("gaussian", "uniform")
STANDBY_RULES = ("uncorrected", "buffers")


@dataclass(frozen=True)
class PPMPConfig(ActorCriticConfig):
    """PPMP's hyperparameters; defaults are the paper's (Section IV) and the authors' code."""

    heads: int = 10
    """Actor heads K; their spread at s gives Sigma_p."""
    lr_predictor: float = 2e-4
    """Adam learning rate of the predictor."""
    buffer_corrections: int = 1600
    """Capacity of the correction buffer B_c."""
    n_p: int = 1500
    """N_P: the predictor stays in standby for this many uncorrected samples."""
    n_q: int = 4000
    """N_Q: the Q-filter chooses between policy and predictor from this many samples on."""
    predictor_sigma: float = 0.025
    """Size of the noise on the predictor's action, as a fraction of the action range: the std
    (gaussian) or the total width (uniform) of ``predictor_noise``."""
    c_s: float = 0.5
    """Selector scale c_s, as a fraction of the action range (upper bound of the correction)."""
    resolution: float = 0.125
    """The d the agent assumes, as a fraction of the action range; the offset is c_o = 2 d."""
    sigma_hh: float = 1e-8
    """Feedback covariance Sigma_hh = sigma_hh * I."""
    offset_mode: OffsetMode = "paper"
    """paper: G diag(c_s) + 1 c_o^T (offset in every entry); diagonal: G diag(c_s) + diag(c_o)."""
    use_predictor: bool = True
    """False gives PMP: no predictor, no Q-filter."""
    covariance_from_target: bool = True
    """Sigma_p from the target actor's heads, as the authors' code does (else the online actor)."""
    # -- fidelity switches (ARCHITECTURE.md, "Fidelity to the authors' code") ---------------------
    predictor_noise: str = field(default="gaussian", metadata={"implicit": "gaussian"})
    """gaussian (the paper's text: N(0, sigma^2)) or uniform (the authors' code: width sigma, centred)."""
    store_unclipped: bool = field(default=False, metadata={"implicit": False})
    """B_c gets the corrected action before it is clipped to the bounds (the authors' code)."""
    standby_rule: str = field(default="uncorrected", metadata={"implicit": "uncorrected"})
    """When the predictor leaves standby: uncorrected (N_P samples without feedback seen) or buffers
    (the authors' code: |B| - |B_c| >= N_P, with |B_c| the capped size of the correction buffer)."""
    # -- beyond the paper (docs/guide/results.md, "PPMP's actor saturates") ------------------------
    actor_bc: float = field(default=0.0, metadata={"implicit": 0.0})
    """lambda: the actor also regresses on a B_c minibatch each update, with this weight (losses.actor_bc_loss;
    0: off, the paper's actor learns from the critic only)."""
    actor_bc_filter: bool = field(default=False, metadata={"implicit": False})
    """Q-filter the actor's regression (Nair et al. 2018): a (state, head) counts only where the critic
    values the corrected action above the head's own."""


class PPMP(ActorCriticAgent):
    """PPMP (and PMP with ``use_predictor=False``)."""

    name = "ppmp"
    takes_feedback = True
    config_cls = PPMPConfig
    config: PPMPConfig

    def __init__(self, observation_space: gym.spaces.Box, action_space: gym.spaces.Box,
                 config: PPMPConfig, rng: np.random.Generator, compute: Compute | None = None) -> None:
        if config.offset_mode not in ("paper", "diagonal"):
            raise ValueError(f"offset_mode must be 'paper' or 'diagonal', got {config.offset_mode!r}")
        for name, allowed in (("predictor_noise", PREDICTOR_NOISE), ("standby_rule", STANDBY_RULES)):
            if getattr(config, name) not in allowed:
                raise ValueError(f"{name} must be one of {', '.join(allowed)}, got {getattr(config, name)!r}")
        if not config.actor_bc >= 0:
            raise ValueError(f"actor_bc must be a number >= 0, got {config.actor_bc!r}")
        if config.heads < 2:
            raise ValueError(f"PPMP needs at least 2 heads to estimate Sigma_p, got heads={config.heads}")
        super().__init__(observation_space, action_space, config, rng, compute)
        c = config
        span = (self.high - self.low).astype(np.float64)
        self.center = (self.high + self.low).astype(np.float64) / 2
        self.half_range = span / 2
        self.c_s = c.c_s * span
        self.c_o = 2.0 * c.resolution * span
        self.sigma_hh = c.sigma_hh * np.eye(self.act_dim)
        self.predictor_std = c.predictor_sigma * span
        self.predictor = Predictor(self.obs_dim, self.act_dim, self.low, self.high, make_generator(rng), c.hidden,
                                   init=c.init, bn_affine=c.bn_affine).to(self.device)
        self.predictor_learner: RegressionLearner | AutogradRegression = (
            AutogradRegression(self.predictor, c.lr_predictor, self.compute.precision) if c.bn_affine else
            RegressionLearner(self.predictor, c.lr_predictor, Precision(self.compute.precision)))
        self.predictor_opt = self.predictor_learner.opt
        self.corrections = ReplayBuffer(c.buffer_corrections, self.obs_dim, self.act_dim)
        self.samples = 0
        self.uncorrected = 0
        self._diag: dict[str, list[float]] = {}

    # -- Algorithm 1, lines 5-7 -----------------------------------------------------------------
    def stage(self) -> str:
        """standby (first N_P uncorrected samples), predictor (until N_Q samples), q_filter."""
        if not self.config.use_predictor or self.uncorrected_count() < self.config.n_p:
            return STANDBY
        return PREDICTOR if self.samples < self.config.n_q else Q_FILTER

    def uncorrected_count(self) -> int:
        """The count the standby rule compares with N_P (see ``standby_rule``)."""
        if self.config.standby_rule == "buffers":
            return len(self.buffer) - len(self.corrections)
        return self.uncorrected

    def predictor_noise(self) -> np.ndarray:
        """The exploration noise added to the predictor's action, in env units."""
        if self.config.predictor_noise == "uniform":
            return self.predictor_std * (self.rng.random(self.act_dim) - 0.5)
        return self.predictor_std * self.rng.standard_normal(self.act_dim)

    def propose(self, obs: np.ndarray) -> Proposal:
        obs_t = self.obs_tensor(obs)
        stage = self.stage()
        with torch.inference_mode():
            heads = self.to_numpy(self.learner.policy(obs_t)[0])
            a_p = self.clip(heads[self.head] + self.noise())
            a_c = None
            source = "policy"
            if stage != STANDBY:
                pred = self.to_numpy(self.predictor_learner.predict(obs_t)[0])
                a_c = self.clip(pred + self.predictor_noise())
                if stage == PREDICTOR:
                    source = "predictor"
                else:
                    q = self.q_filter(obs_t, np.stack([a_p, a_c]))
                    source = "predictor" if q[1] > q[0] else "policy"
            # The Selector's heads, here where the state is already a tensor: nothing changes the networks
            # between propose and correct (the update comes after the env step).
            selector_heads = heads if not self.config.covariance_from_target else \
                self.to_numpy(self.learner.policy(obs_t, target=True)[0])
        a_q = a_c if source == "predictor" and a_c is not None else a_p
        self._note("q_filter/predictor_share", float(source == "predictor"))
        return Proposal(action=a_q, obs=obs, info={"policy_action": a_p, "predicted_action": a_c,
                                                   "source": source, "stage": stage,
                                                   "selector_heads": selector_heads})

    def q_filter(self, obs_t: torch.Tensor, candidates: np.ndarray) -> np.ndarray:
        """Q(s, a) for each candidate action, sharing the critic's state layer."""
        with torch.inference_mode():
            return self.to_numpy(self.learner.q_values(obs_t, torch.as_tensor(candidates, device=self.device)))

    # -- Algorithm 1, lines 8-12: the Selector ---------------------------------------------------
    def policy_covariance(self, obs: np.ndarray, heads: np.ndarray | None = None) -> np.ndarray:
        """Sigma_p from the K heads at s (of the target actor, or the actor without ``covariance_from_target``),
        in normalised action units as in the authors' code; ``heads``: those heads' actions, already computed."""
        if heads is None:
            with torch.inference_mode():
                heads = self.to_numpy(self.learner.policy(self.obs_tensor(obs), self.config.covariance_from_target)[0])
        return policy_covariance((heads - self.center) / self.half_range)

    def correct(self, proposal: Proposal, h: np.ndarray | None) -> np.ndarray:
        sigma_p = self.policy_covariance(proposal.obs, proposal.info.get("selector_heads"))
        gain = selector_gain(sigma_p, self.sigma_hh)
        # The authors' CSV column Gain: diag(G c_s + c_o) averaged over channels and every step.
        self._note("selector/authors_gain", float(np.mean(np.diag(gain) * self.c_s + self.c_o)))
        self._note("selector/collapsed", float(np.all(np.diag(gain) < COLLAPSE_EPSILON)))
        if h is None:
            return proposal.action
        e_hat = correction_matrix(gain, self.c_s, self.c_o, self.config.offset_mode)
        raw = corrected(proposal.action, h, e_hat)
        action = np.clip(raw, self.low, self.high).astype(np.float32)  # = merge(...)
        stored = raw.astype(np.float32) if self.config.store_unclipped else action
        self.corrections.add(proposal.obs, stored, 0.0, proposal.obs, False)
        self._note("selector/gain", float(np.mean(np.diag(gain))))
        self._note("selector/clipped", float(np.any(raw != action.astype(np.float64))))
        return action

    # -- the policy PPMP would deploy ----------------------------------------------------------------
    def act_deployed(self, obs: np.ndarray) -> np.ndarray:
        """The stage's choice, noise free and with no teacher: the actor (mean of the heads, as
        ``act_greedy``) in standby, the predictor before N_Q, then the Q-filter's pick of the two."""
        a_p = self.act_greedy(obs)
        stage = self.stage()
        if stage == STANDBY:
            return a_p
        obs_t = self.obs_tensor(obs)
        with torch.inference_mode():
            a_c = self.clip(self.to_numpy(self.predictor_learner.predict(obs_t)[0]))
        if stage == PREDICTOR:
            return a_c
        q = self.q_filter(obs_t, np.stack([a_p, a_c]))
        return a_c if q[1] > q[0] else a_p

    def deploys_greedy(self) -> bool:
        return self.stage() == STANDBY

    # -- learning ---------------------------------------------------------------------------------
    def observe(self, transition: Transition) -> None:
        super().observe(transition)
        self.samples += 1
        self.uncorrected += transition.feedback is None

    def predictor_ready(self) -> bool:
        return self.config.use_predictor and len(self.corrections) > self.config.batch_size

    def behaviour_cloning(self) -> tuple[float, bool]:
        return self.config.actor_bc, self.config.actor_bc_filter

    def demonstrations(self) -> dict[str, torch.Tensor] | None:
        """A B_c minibatch for ``actor_bc`` once B_c holds more than a batch (the predictor's rule)."""
        if self.config.actor_bc <= 0 or len(self.corrections) <= self.config.batch_size:
            return None
        return self.corrections.sample(self.config.batch_size, self.rng, self.compute.device)

    def update(self) -> dict[str, float]:
        out = super().update()
        if self.predictor_ready():
            out["loss/predictor"] = self._predictor_step()
        return out

    def _predictor_step(self) -> float:
        batch = self.corrections.sample(self.config.batch_size, self.rng, self.compute.device)
        return self.predictor_learner.step(batch)

    def __setstate__(self, state: dict[str, Any]) -> None:
        super().__setstate__(state)
        self.predictor_learner.rebind()

    # -- bookkeeping --------------------------------------------------------------------------------
    def _note(self, key: str, value: float) -> None:
        self._diag.setdefault(key, []).append(value)

    def diagnostics(self) -> dict[str, float]:
        out = {k: float(np.mean(v)) for k, v in self._diag.items() if v}
        out.update(super().diagnostics())
        if "q_filter/predictor_share" in out:
            out["actor/share"] = 1.0 - out["q_filter/predictor_share"]
        if self.config.use_predictor:
            out["agent/stage"] = float([STANDBY, PREDICTOR, Q_FILTER].index(self.stage()))
        else:
            out.pop("q_filter/predictor_share", None)
        self._diag = {}
        return out

    def _modules(self) -> dict[str, Any]:
        return {**super()._modules(), "predictor": self.predictor, "predictor_opt": self.predictor_opt}

    def state_dict(self, include_optimizers: bool = True) -> dict[str, Any]:
        state = super().state_dict(include_optimizers)
        state.update(samples=self.samples, uncorrected=self.uncorrected)
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.samples = int(state.get("samples", 0))
        self.uncorrected = int(state.get("uncorrected", 0))
