"""The learning step of DDPG and PPMP/PMP written out by hand: the same maths as agents/losses.py
with torch.optim.Adam (agents/reference.py keeps that version as the oracle), in far fewer ops.

Profiled (docs/guide/throughput.md, "The update's profile"), three quarters of the autograd
update was not its big matrix products but dispatch, graph bookkeeping, small ops and optimiser
passes. Here:

- each network's parameters are views into one flat tensor (``FlatParams``); the modules'
  ``nn.Parameter`` objects alias the same memory, so acting, checkpoints and the reference path see
  every step;
- forward and backward of the plain ReLU MLPs are written out (``forward``/``backward`` below) with
  no autograd graph; weight gradients are written straight into a flat gradient tensor;
- one fused Adam kernel call per network on its flat slice (``FlatAdam``: Adam is elementwise, so
  this is exactly a per-tensor Adam) and one ``lerp_`` for all target networks;
- the K-head actor loss backpropagates its constant dL/dQ = -1/N without the outer product that
  autograd forms for it.

``Precision`` says where the matrix products run: fp32, or bf16 (inputs and weights rounded to
bfloat16, products accumulated in fp32 by the BLAS and returned in bf16, everything else fp32:
master weights, gradients, optimiser state, losses).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

_threshold_backward = torch.ops.aten.threshold_backward.default  # ReLU's backward, as autograd runs it
_tanh_backward = torch.ops.aten.tanh_backward.default


class FlatParams:
    """The parameters of ``modules`` as views into one flat tensor, with a flat gradient beside it.

    The modules' parameters are replaced by ``nn.Parameter`` objects that alias slices of
    ``data``; ``rebind`` does that again (after a deepcopy or unpickling, which clone parameters).
    """

    def __init__(self, modules: Sequence[nn.Module]) -> None:
        self.modules = list(modules)
        self.layout: list[tuple[int, str, int, torch.Size]] = []  # (module index, name, offset, shape)
        spans, offset = [], 0
        for i, m in enumerate(self.modules):
            start = offset
            for name, p in m.named_parameters():
                self.layout.append((i, name, offset, p.shape))
                offset += p.numel()
            spans.append((start, offset))
        first = next(self.modules[0].parameters())
        self.data = torch.empty(offset, dtype=torch.float32, device=first.device)
        self.grad = torch.zeros_like(self.data)
        with torch.no_grad():
            for i, name, o, shape in self.layout:
                self.data[o:o + shape.numel()].copy_(self.modules[i].get_parameter(name).reshape(-1))
        self.spans = spans
        self.rebind()

    def rebind(self) -> None:
        """Point every module parameter at its slice of ``data`` (values move from ``data``)."""
        for i, name, o, shape in self.layout:
            owner_name, _, leaf = name.rpartition(".")
            m = self.modules[i]
            owner = m.get_submodule(owner_name) if owner_name else m
            old = owner._parameters[leaf]
            owner._parameters[leaf] = nn.Parameter(self.view(o, shape), requires_grad=old.requires_grad)

    def view(self, offset: int, shape: torch.Size, grad: bool = False) -> torch.Tensor:
        t = self.grad if grad else self.data
        return t[offset:offset + shape.numel()].view(shape)

    def span(self, module: nn.Module) -> tuple[int, int]:
        return self.spans[next(i for i, m in enumerate(self.modules) if m is module)]

    def linears(self, module: nn.Module) -> list[Layer]:
        """The module's Linear layers in order, as (W, b, dW, db) views."""
        i = next(k for k, m in enumerate(self.modules) if m is module)
        entries = {name: (o, shape) for k, name, o, shape in self.layout if k == i}
        out = []
        for lname, layer in module.named_modules():
            if isinstance(layer, nn.Linear):
                w, b = entries[f"{lname}.weight"], entries[f"{lname}.bias"]
                out.append(Layer(self.view(*w), self.view(*b), self.view(*w, grad=True), self.view(*b, grad=True)))
        return out


@dataclass(frozen=True)
class Layer:
    """One Linear layer's weight (out, in), bias, and their gradient slots."""

    w: torch.Tensor
    b: torch.Tensor
    dw: torch.Tensor
    db: torch.Tensor


class FlatAdam:
    """Adam (torch's fused CPU/CUDA kernel) over one module's slice of a ``FlatParams``.

    ``state_dict``/``load_state_dict`` speak ``torch.optim.Adam``'s format, per parameter, so
    checkpoints are the same as with one Adam per network.
    """

    def __init__(self, flat: FlatParams, module: nn.Module, lr: float,
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        self.flat, self.module = flat, module
        start, end = flat.span(module)
        self.start, self.end = start, end
        self.lr, self.betas, self.eps = lr, betas, eps
        self.param, self.grad = flat.data[start:end], flat.grad[start:end]
        self.exp_avg = torch.zeros_like(self.param)
        self.exp_avg_sq = torch.zeros_like(self.param)
        self.step_count = torch.zeros((), dtype=torch.float32, device=self.param.device)

    def rebind(self) -> None:
        """Re-take the slices after ``FlatParams`` was copied (deepcopy keeps views as views)."""
        self.param, self.grad = self.flat.data[self.start:self.end], self.flat.grad[self.start:self.end]

    def step(self) -> None:
        self.step_count += 1
        torch._fused_adam_([self.param], [self.grad], [self.exp_avg], [self.exp_avg_sq], [], [self.step_count],
                           amsgrad=False, lr=self.lr, beta1=self.betas[0], beta2=self.betas[1], weight_decay=0.0,
                           eps=self.eps, maximize=False, grad_scale=None, found_inf=None)

    def _torch_adam(self) -> torch.optim.Adam:
        return torch.optim.Adam(self.module.parameters(), lr=self.lr, betas=self.betas, eps=self.eps, fused=True)

    def _slices(self):
        """(parameter, slice of the flat moments) for each of the module's parameters."""
        base = self.start
        for p in self.module.parameters():
            n = p.numel()
            yield p, slice(base - self.start, base - self.start + n)
            base += n

    def state_dict(self) -> dict:
        opt = self._torch_adam()
        if float(self.step_count) > 0:
            for p, s in self._slices():
                opt.state[p] = {"step": self.step_count.clone(), "exp_avg": self.exp_avg[s].view_as(p).clone(),
                                "exp_avg_sq": self.exp_avg_sq[s].view_as(p).clone()}
        return opt.state_dict()

    def load_state_dict(self, state: dict) -> None:
        opt = self._torch_adam()
        opt.load_state_dict(state)
        self.exp_avg.zero_()
        self.exp_avg_sq.zero_()
        self.step_count.zero_()
        with torch.no_grad():
            for p, s in self._slices():
                st = opt.state.get(p)
                if st:
                    self.exp_avg[s].copy_(st["exp_avg"].reshape(-1))
                    self.exp_avg_sq[s].copy_(st["exp_avg_sq"].reshape(-1))
                    self.step_count.fill_(float(st["step"]))


# -- the matrix products, in the chosen precision -------------------------------------------------
class Precision:
    """Where the matrix products run. fp32: as they are; bf16: inputs rounded to bfloat16 first."""

    def __init__(self, name: str = "fp32") -> None:
        self.name = name
        self.low = torch.bfloat16 if name == "bf16" else None

    def weights(self, layers: list[Layer]) -> list[torch.Tensor]:
        """The weights as the products read them (bf16 copies made once per use of a network)."""
        return [ly.w if self.low is None else ly.w.to(self.low) for ly in layers]

    def addmm(self, b: torch.Tensor, x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """b + x @ w.T (a Linear layer)."""
        if self.low is None:
            return torch.addmm(b, x, w.t())
        return torch.addmm(b.to(self.low), x.to(self.low), w.t()).float()

    def mm(self, a: torch.Tensor, b: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
        if self.low is None:
            return torch.mm(a, b) if out is None else torch.mm(a, b, out=out)
        r = torch.mm(a.to(self.low), b.to(self.low))
        return r.float() if out is None else out.copy_(r)


def forward(x: torch.Tensor, layers: list[Layer], ws: list[torch.Tensor], p: Precision) -> list[torch.Tensor]:
    """Activations of a ReLU MLP: [x, relu(h1), ..., pre-activation of the last layer]."""
    acts = [x]
    for i, (ly, w) in enumerate(zip(layers, ws, strict=True)):
        z = p.addmm(ly.b, acts[-1], w)
        if i < len(layers) - 1:
            z.relu_()
        acts.append(z)
    return acts


def backward(d: torch.Tensor, acts: list[torch.Tensor], layers: list[Layer], ws: list[torch.Tensor],
             p: Precision, weights: bool = True) -> torch.Tensor:
    """Backpropagate dL/d(last pre-activation) through the MLP of ``forward``.

    Writes dW, db into the layers' gradient slots (unless ``weights`` is False) and returns
    dL/d(pre-activation of the first layer); its input gradient is ``mm(result, W_0)``.
    """
    for i in range(len(layers) - 1, -1, -1):
        ly = layers[i]
        if weights:
            p.mm(d.t(), acts[i], out=ly.dw)
            torch.sum(d, 0, out=ly.db)
        if i > 0:
            d = _threshold_backward(p.mm(d, ws[i]), acts[i], 0)
    return d


def _linear_modules(module: nn.Module) -> list[nn.Linear]:
    """The module's Linear layers in order (those of a ReLU MLP: its Affine layers have none)."""
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


def _mlp(x: torch.Tensor, linears: Sequence[nn.Linear]) -> torch.Tensor:
    """Linear, ReLU, ..., Linear as the modules compute it (``F.linear`` of a 2-D input is this ``addmm``)."""
    for lin in linears[:-1]:
        x = torch.addmm(lin.bias, x, lin.weight.t()).relu_()
    return torch.addmm(linears[-1].bias, x, linears[-1].weight.t())


class ActorCriticLearner:
    """The critic step, the K-head actor step and the soft target update of ``ActorCriticAgent``.

    The maths of ``agents.losses`` (td_target, critic_loss, actor_loss) and of Adam, step for step:
    the critic moves first, the actor's loss reads the moved critic, then every target network
    moves by tau.
    """

    def __init__(self, actor: nn.Module, critic: nn.Module, actor_target: nn.Module, critic_target: nn.Module,
                 lr_actor: float, lr_critic: float, gamma: float, tau: float, heads: int,
                 precision: Precision, bc_weight: float = 0.0, bc_filter: bool = False) -> None:
        self.actor, self.critic = actor, critic
        self.bc_weight, self.bc_filter = bc_weight, bc_filter
        self.online = FlatParams([critic, actor])
        self.target = FlatParams([critic_target, actor_target])
        self.critic_opt = FlatAdam(self.online, critic, lr_critic)
        self.actor_opt = FlatAdam(self.online, actor, lr_actor)
        self.gamma, self.tau, self.heads = gamma, tau, heads
        self.p = precision
        self._views(actor, critic, actor_target, critic_target)

    def _views(self, actor, critic, actor_target, critic_target) -> None:
        self.a_layers, self.c_layers = self.online.linears(actor), self.online.linears(critic)
        self.at_layers, self.ct_layers = self.target.linears(actor_target), self.target.linears(critic_target)
        self.center, self.half = actor.bound.center, actor.bound.half_range
        self.act_dim = actor.act_dim
        self.half_k = self.half.repeat(self.heads)  # the bound of each (head, channel) output
        self.h0 = self.c_layers[0].w.shape[0]
        self.acting_layers = {False: _linear_modules(actor), True: _linear_modules(actor_target)}
        self.critic_linears = _linear_modules(critic)

    def rebind(self, actor, critic, actor_target, critic_target) -> None:
        """After a deepcopy/unpickle: the modules alias the copied flat tensors again."""
        self.online.rebind()
        self.target.rebind()
        self.critic_opt.rebind()
        self.actor_opt.rebind()
        self._views(actor, critic, actor_target, critic_target)

    def critic_q(self, obs, action, layers, ws):
        """Q(s, a) with its activations: relu(l1(s)), then [f; a] through the rest."""
        p = self.p
        f = p.addmm(layers[0].b, obs, ws[0]).relu_()
        acts = forward(torch.cat([f, action], dim=-1), layers[1:], ws[1:], p)
        return f, acts

    def step(self, batch: dict[str, torch.Tensor], demo: dict[str, torch.Tensor] | None = None) -> dict[str, float]:
        """One critic and one actor step on ``batch``, then the soft update; returns the losses.

        ``demo``, a minibatch of B_c, adds the actor's regression on it (losses.actor_bc_loss,
        weight ``bc_weight``) to the actor step.
        """
        out = {"loss/critic": self._critic_step(batch)}
        out.update(self._actor_step(batch["obs"], demo))
        self.target.data.lerp_(self.online.data, self.tau)
        return out

    # -- acting: the modules' forward written out, op for op (the same bits), without their call overhead --
    # It reads each Linear module's weight as the module holds it (its slice of the flat tensor here, or of
    # agents/vectorized.py's stacked tensors when seeds train in lockstep), so acting sees what the modules see.
    def policy(self, obs: torch.Tensor, target: bool = False) -> torch.Tensor:
        """Every head's action at ``obs`` (B, obs_dim) -> (B, K, act), as ``MultiHeadActor.forward`` (of the
        target actor with ``target``) computes it, always in fp32: acting never ran in bf16."""
        x = _mlp(obs, self.acting_layers[target])
        return self.center + self.half * torch.tanh(x.view(obs.shape[0], self.heads, self.act_dim))

    def q_values(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q(s, a) of one state (1, obs_dim) and M candidate actions (M, act) -> (M,), as ``Critic`` computes it:
        the state layer once, then [f; a] through the rest."""
        first, *rest = self.critic_linears
        f = torch.addmm(first.bias, obs, first.weight.t()).relu_()
        return _mlp(torch.cat([f.expand(len(actions), -1), actions], dim=-1), rest).view(-1)

    def td_target(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """y = r + gamma (1 - done) Q'(s', pi'_j(s')), the head j stored with each transition."""
        p, n = self.p, batch["obs"].shape[0]
        at_w, ct_w = p.weights(self.at_layers), p.weights(self.ct_layers)
        pre = forward(batch["next_obs"], self.at_layers, at_w, p)[-1].view(n, self.heads, self.act_dim)
        idx = batch["head"].view(-1, 1, 1).expand(-1, 1, self.act_dim)
        next_action = torch.addcmul(self.center, self.half, torch.tanh(pre.gather(1, idx).squeeze(1)))
        q_next = self.critic_q(batch["next_obs"], next_action, self.ct_layers, ct_w)[1][-1]
        return torch.addcmul(batch["reward"], 1.0 - batch["done"], q_next, value=self.gamma)

    def _critic_step(self, batch: dict[str, torch.Tensor]) -> float:
        p = self.p
        y = self.td_target(batch)
        # J^Q = mean (Q(s, a) - y)^2 and its gradient
        c_w = p.weights(self.c_layers)
        f, acts = self.critic_q(batch["obs"], batch["action"], self.c_layers, c_w)
        diff = acts[-1] - y
        loss = float(torch.dot(diff.view(-1), diff.view(-1))) / diff.numel()
        dz = backward(diff.mul_(2.0 / diff.numel()), acts, self.c_layers[1:], c_w[1:], p)
        # through the join layer to the state features only (the action is data here): dz W_f
        df = _threshold_backward(p.mm(dz, c_w[1][:, :self.h0]), f, 0)
        first = self.c_layers[0]
        p.mm(df.t(), batch["obs"], out=first.dw)
        torch.sum(df, 0, out=first.db)
        self.critic_opt.step()
        return loss

    def _actor_step(self, obs: torch.Tensor, demo: dict[str, torch.Tensor] | None = None) -> dict[str, float]:
        """-Q of every head on every state, mean over states, summed over heads (losses.actor_loss);
        with ``demo`` also the regression on it (losses.actor_bc_loss), in one pass over both batches."""
        p, n, k, a = self.p, obs.shape[0], self.heads, self.act_dim
        c_w, a_w = p.weights(self.c_layers), p.weights(self.a_layers)
        acts = forward(obs if demo is None else torch.cat([obs, demo["obs"]]), self.a_layers, a_w, p)
        t_all = torch.tanh(acts[-1])
        t = t_all[:n]
        heads = torch.addcmul(self.center, self.half, t.view(n, k, a))
        # Critic.q_many: the join layer's state half once per state, its action half per head
        join, w_join = self.c_layers[1], c_w[1]
        f = p.addmm(self.c_layers[0].b, obs, c_w[0]).relu_()
        state_part = p.addmm(join.b, f, w_join[:, :self.h0])
        # the action half W_a: a copy first, as (act, h1), for a product with the inner dimension act
        # (1 or 2) runs much faster from contiguous rows than from W's strided columns
        w_a = w_join[:, self.h0:].t().contiguous()
        if a == 1 and p.low is None:  # an outer product: the BLAS call with inner dimension 1 costs 1.6x this mul,
            x = torch.mul(heads.view(n * k, 1), w_a)  # which gives its bits (no sum to round)
        else:
            x = p.mm(heads.view(n * k, a), w_a)
        x = x.view(n, k, -1).add_(state_part.unsqueeze(1))
        x = x.view(n * k, -1)
        rest = self.c_layers[2:]
        if not rest:  # the join layer is the output layer: Q = x
            loss = -float(x.sum()) / n
            d = torch.full((n * k, 1), -1.0 / n, device=obs.device)
        else:
            x.relu_()
            q = forward(x, rest, c_w[2:], p)
            loss = -float(q[-1].sum()) / n
            # dL/dQ = -1/N for every (state, head); the critic is frozen, so only input gradients
            if len(rest) == 1:  # dL/dx = -W_out / N on every row: no outer product
                d = (rest[0].w * (-1.0 / n)).expand(n * k, -1)
            else:
                d = torch.full((n * k, 1), -1.0 / n, device=obs.device)
                d = p.mm(backward(d, q, rest, c_w[2:], p, weights=False), c_w[2])
            d = _threshold_backward(d, x, 0)
        d_heads = p.mm(d, w_join[:, self.h0:])  # (N K, act)
        d_pre = _tanh_backward(d_heads.view(n, k * a).mul_(self.half_k), t)
        out = {"loss/actor": loss / k}
        if demo is not None:
            d_bc, out["loss/actor_bc"] = self._bc_gradient(demo, t_all[n:].view(-1, k, a), c_w)
            d_pre = torch.cat([d_pre, d_bc])
        backward(d_pre, acts, self.a_layers, a_w, p)
        self.actor_opt.step()
        return out

    def _bc_gradient(self, demo: dict[str, torch.Tensor], t: torch.Tensor,
                     c_w: list[torch.Tensor]) -> tuple[torch.Tensor, float]:
        """dL/d(pre-tanh) of losses.actor_bc_loss for the demo rows (t: their tanh, (N, K, act)), and the loss."""
        n, k, a = t.shape
        diff = t - ((demo["action"] - self.center) / self.half).unsqueeze(1)  # normalised units
        sq = diff.square().mean(dim=-1)  # (N, K)
        if self.bc_filter:  # Q(s, a) > Q(s, pi_j(s)) on the moved critic, as the actor's own loss reads it
            heads = torch.addcmul(self.center, self.half, t).view(n * k, a)
            q_heads = self.critic_q(demo["obs"].repeat_interleave(k, 0), heads, self.c_layers, c_w)[1][-1]
            q_demo = self.critic_q(demo["obs"], demo["action"], self.c_layers, c_w)[1][-1]
            mask = (q_demo.view(n, 1) > q_heads.view(n, k)).to(t.dtype)
            sq = sq * mask
            diff = diff * mask.unsqueeze(-1)
        loss = self.bc_weight * float(sq.sum()) / n
        d_t = diff.mul_(2.0 * self.bc_weight / (n * a))
        return _tanh_backward(d_t.view(n, k * a), t.view(n, k * a)), loss


class RegressionLearner:
    """The predictor step (losses.predictor_loss, Adam): mean (P(s) - a)^2 over a batch of B_c."""

    def __init__(self, predictor: nn.Module, lr: float, precision: Precision) -> None:
        self.predictor = predictor
        self.flat = FlatParams([predictor])
        self.opt = FlatAdam(self.flat, predictor, lr)
        self.p = precision
        self._views()

    def _views(self) -> None:
        self.layers = self.flat.linears(self.predictor)
        self.linears = _linear_modules(self.predictor)
        self.center, self.half = self.predictor.bound.center, self.predictor.bound.half_range

    def rebind(self) -> None:
        self.flat.rebind()
        self.opt.rebind()
        self._views()

    def predict(self, obs: torch.Tensor) -> torch.Tensor:
        """P(s) at ``obs`` (B, obs_dim) -> (B, act), as ``Predictor.forward`` computes it (fp32, op for op, from the
        module's weights as ``ActorCriticLearner.policy`` reads them)."""
        return self.center + self.half * torch.tanh(_mlp(obs, self.linears))

    def step(self, batch: dict[str, torch.Tensor]) -> float:
        p = self.p
        ws = p.weights(self.layers)
        acts = forward(batch["obs"], self.layers, ws, p)
        t = torch.tanh(acts[-1])
        diff = torch.addcmul(self.center, self.half, t).sub_(batch["action"])
        loss = float(torch.dot(diff.view(-1), diff.view(-1))) / diff.numel()
        d_pre = _tanh_backward(diff.mul_(self.half).mul_(2.0 / diff.numel()), t)
        backward(d_pre, acts, self.layers, ws, p)
        self.opt.step()
        return loss
