"""The DDPG step compiled (opt-in, ``--compile``): ``singlib.ddpg.ddpg_step``'s arithmetic written out by hand and
compiled with ``torch.compile`` (inductor) once per process.

What it is. ``ddpg_step`` builds an autograd graph every step and walks it back; here the same step is two plain
functions of tensors, forward and backward written out (the matrix multiplies, ReLU's masks, tanh' = 1 - tanh^2,
the losses' derivatives), which inductor compiles into a few fused C++ loops around the matrix multiplies:

1. ``critic_gradients``: the target y = r + gamma (1 - done) Q'(s', mu'(o')), Q(s, a), the critic loss and its
   gradient with respect to every critic weight; the caller then takes the critic's fused Adam step;
2. ``actor_gradients``: the actor's pre-activation, the action, Q(s, mu(o)) through the *updated* critic, the actor
   loss (the pre-activation penalty, the imitation term where there is one) and its gradient with respect to every
   actor weight; then the actor's fused Adam step, then both ``soft_update``\\ s, and the statistics.

The order, the losses and the optimiser (the same ``torch.optim.Adam(fused=True)`` objects, fed these gradients)
are ``ddpg_step``'s. It works on one agent (``nn.Linear`` weights, (out, in)) and on the K stacked members of
``singlib.ensemble`` (weights (K, in, out)); the batch may be full or the epoch's last, shorter one (a second
compiled graph of that shape, compiled once). Behaviour cloning (method 'bc') is the actor half alone.

How close. The floats agree with ``ddpg_step`` to rounding, not bit for bit: inductor fuses the pointwise work
and sums in another order (tests/test_compiled_step.py: one step's weights within 1e-5 of ``ddpg_step``'s; a tiny
run chooses the same best epochs). Deterministic as the eager step is: the same plan, device, torch version and
thread count give the same bits every run (the generated code and its order of sums are fixed by the shapes and
the thread count at compile time).

Why opt-in. It took 0.78-1.02 of ``ddpg_step``'s time on this project's busy 2-core CPU (0.94 at K = 5 and 9 in the
longest run; ``benchmarks/bench_ensemble.py``, docs/performance.md): what is left above the matrix multiplies is
mostly the fused Adam steps and the soft update, which it runs unchanged. That is below the 15 % and the exact
equality that would make it the default, and a first compile costs tens of seconds to minutes a process.

Shapes. Each shape compiles once a process (``dynamic=False``): the full batch and the epoch's last, shorter one, for
each K. More than torch's recompile limit (8) of them in one process run the same functions uncompiled, with
torch's warning. Devices: the CPU (needs a C++ compiler) is what is tested; on a GPU inductor needs Triton
(``check_compilable`` tries the device first).
"""

from __future__ import annotations

import functools
import math

import torch

from .config import DDPGConfig
from .ddpg import Batch, soft_update
from .device import resolve_device

# ------------------------------------------------------------------------------------------------
# The layers, written out: ``stacked`` is K members with weights (K, in, out) (``singlib.ensemble.StackedMLP``),
# else one agent's nn.Linear weights (out, in). Batches are (K, B, width) or (B, width).
# ------------------------------------------------------------------------------------------------


def _linear(x, weight, bias, stacked: bool):
    return torch.baddbmm(bias.unsqueeze(1), x, weight) if stacked else torch.addmm(bias, x, weight.t())


def _forward(x, weights, biases, stacked: bool):
    """(inputs of every layer, output): ReLU between the layers, nothing after the last (``singlib.ddpg.mlp``)."""
    inputs = []
    for i, (weight, bias) in enumerate(zip(weights, biases, strict=True)):
        inputs.append(x)
        x = _linear(x, weight, bias, stacked)
        if i < len(weights) - 1:
            x = torch.relu(x)
    return inputs, x


def _backward(grad_out, inputs, weights, stacked: bool, first_columns: int | None = None):
    """(weight gradients, bias gradients, input gradient) of an MLP whose forward pass had these layer inputs, for
    the gradient ``grad_out`` of its output. Each weight gradient has its weight's layout (what fused Adam needs).
    first_columns None: no input gradient (None); else the gradient of the first layer's input columns from
    ``first_columns`` on (the critic's action columns)."""
    weight_grads, bias_grads = [None] * len(weights), [None] * len(weights)
    grad = grad_out
    for i in reversed(range(len(weights))):
        x, weight = inputs[i], weights[i]
        weight_grads[i] = torch.bmm(x.transpose(1, 2), grad) if stacked else torch.mm(grad.t(), x)
        bias_grads[i] = grad.sum(-2)
        if i > 0:                                   # to the layer below, through the ReLU that made this input
            grad = torch.bmm(grad, weight.transpose(1, 2)) if stacked else torch.mm(grad, weight)
            grad = torch.where(x > 0, grad, torch.zeros_like(grad))
    if first_columns is None:
        return weight_grads, bias_grads, None
    weight = weights[0][:, first_columns:, :] if stacked else weights[0][:, first_columns:]
    return weight_grads, bias_grads, torch.bmm(grad, weight.transpose(1, 2)) if stacked else torch.mm(grad, weight)


def _q_value(state, action, weights, biases, stacked: bool):
    inputs, q = _forward(torch.cat([state, action], -1), weights, biases, stacked)
    return inputs, q.squeeze(-1)


# ------------------------------------------------------------------------------------------------
# The two halves of a step, as torch.compile compiles them (no autograd: every input is a plain tensor)
# ------------------------------------------------------------------------------------------------


def critic_gradients(critic_w, critic_b, actor_target_w, actor_target_b, critic_target_w, critic_target_b,
                     full_state, action, reward, done, next_actor_obs, next_full_state, gamma: float,
                     stacked: bool):
    """(critic loss, mean Q(s, a), weight gradients, bias gradients) of ``ddpg_step``'s critic half: the loss
    mean_B (Q(s, a) - y)^2 against y = r + gamma (1 - done) Q'(s', tanh(mu'(o')))."""
    _, next_preact = _forward(next_actor_obs, actor_target_w, actor_target_b, stacked)
    _, next_q = _q_value(next_full_state, torch.tanh(next_preact), critic_target_w, critic_target_b, stacked)
    y = reward + gamma * (1.0 - done) * next_q
    inputs, q = _q_value(full_state, action, critic_w, critic_b, stacked)
    error = q - y
    loss = error.pow(2).mean(-1)
    grad_q = error * (2.0 / error.shape[-1])                                 # d loss / d q
    weight_grads, bias_grads, _ = _backward(grad_q.unsqueeze(-1), inputs, critic_w, stacked)
    return loss, q.mean(-1), weight_grads, bias_grads


def actor_gradients(actor_w, actor_b, critic_w, critic_b, actor_obs, full_state, heuristic_action, critic_loss,
                    mean_q, imitation_weight, preactivation_weight: float, preactivation_threshold: float,
                    cloning: bool, stacked: bool):
    """(statistics (..., 6) in ``ddpg.STAT_NAMES`` order, weight gradients, bias gradients) of ``ddpg_step``'s actor
    half: the loss -mean_B Q(s, tanh(mu(o))) (not for cloning) + lambda imitation + the pre-activation penalty,
    differentiated with respect to the actor's weights only. heuristic_action None: no imitation term;
    imitation_weight: lambda, a tensor, () for one agent or (K,) for stacked ones."""
    inputs, preact = _forward(actor_obs, actor_w, actor_b, stacked)
    action = torch.tanh(preact)
    rows, width = preact.shape[-2], preact.shape[-1]
    # the penalty w relu(m - t)^2, m = mean |preact|, and its gradient w 2 relu(m - t) sign(preact) / (B A)
    magnitude = preact.abs().mean((-2, -1))
    excess = torch.relu(magnitude - preactivation_threshold)
    penalty = preactivation_weight * excess.pow(2)
    grad_preact = ((preactivation_weight * 2.0 / (rows * width)) * excess)[..., None, None] * torch.sign(preact)
    loss = penalty
    grad_action = torch.zeros_like(action)
    if not cloning:                                 # - mean_B Q(s, a), through the critic to its action inputs
        critic_inputs, q = _q_value(full_state, action, critic_w, critic_b, stacked)
        loss = loss - q.mean(-1)
        grad_q = torch.full_like(q, -1.0 / rows).unsqueeze(-1)
        _, _, grad_action = _backward(grad_q, critic_inputs, critic_w, stacked, full_state.shape[-1])
    imitation = torch.full_like(loss, math.nan)
    if heuristic_action is not None:                # lambda mean_B [2 (1 - cos pi da0) + da1^2]
        weight = imitation_weight[..., None]        # lambda () of one agent or (K,) of stacked ones, per row
        angle = math.pi * (action[..., 0] - heuristic_action[..., 0])
        reach = action[..., 1] - heuristic_action[..., 1]
        imitation = (2.0 * (1.0 - torch.cos(angle)) + reach.pow(2)).mean(-1)
        loss = loss + imitation_weight * imitation
        scale = weight * (2.0 / rows)
        grad_action = grad_action + torch.stack([scale * math.pi * torch.sin(angle), scale * reach], -1)
    grad_preact = grad_preact + grad_action * (1.0 - action * action)       # tanh' = 1 - tanh^2
    weight_grads, bias_grads, _ = _backward(grad_preact, inputs, actor_w, stacked)
    statistics = torch.stack([critic_loss, loss, mean_q, penalty, magnitude, imitation], -1)
    return statistics, weight_grads, bias_grads


# ------------------------------------------------------------------------------------------------
# Can inductor compile here? Compiling, once per process
# ------------------------------------------------------------------------------------------------


@functools.cache
def compile_problem(device_type: str = "cpu") -> str | None:
    """None where ``torch.compile`` (inductor) compiles and runs a small function on this device type ('cpu',
    'cuda') in this process, else why not, in one line (e.g. no C++ compiler, no Triton). Tried once per process."""
    try:
        probe = torch.compile(lambda x: torch.relu(x * 2.0 + 1.0).sum(-1), backend="inductor", fullgraph=True,
                              dynamic=False)
        with torch.no_grad():
            value = probe(torch.ones(2, 3, device=device_type)).cpu()
        if not torch.equal(value, torch.full((2,), 9.0)):
            return f"a compiled test function gave {value.tolist()}, not [9.0, 9.0]"
    except Exception as error:                 # any failure (no compiler, a compiler that fails) means "cannot"
        lines = str(error).strip().splitlines()
        return f"{type(error).__name__}: {lines[0] if lines else ''}"[:300]
    return None


def check_compilable(device="cpu") -> None:
    """ValueError (one line) where the compiled step cannot run on ``device`` ('cpu', 'cuda', 'auto', a
    torch.device) here (``compile_problem``)."""
    device_type = resolve_device(device).type
    problem = compile_problem(device_type)
    if problem is not None:
        raise ValueError(f"--compile needs torch.compile's inductor backend, which fails here on the {device_type} "
                         f"(torch {torch.__version__}): {problem}; train without --compile")


@functools.cache
def _compiled(function):
    """``function`` compiled once per process (its graphs are cached per shape and flags by torch.compile)."""
    return torch.compile(function, backend="inductor", fullgraph=True, dynamic=False)


# ------------------------------------------------------------------------------------------------
# The step
# ------------------------------------------------------------------------------------------------


def _weights(net) -> tuple[list, list]:
    """(weights, biases) of a network's layers, detached (plain tensors sharing the parameters' memory)."""
    params = [p.detach() for p in net.parameters()]
    return params[0::2], params[1::2]


def _set_gradients(net, weight_grads, bias_grads) -> None:
    """The parameters' .grad, in the parameters' own layout: torch 2.13's CPU fused Adam gives wrong updates for a
    gradient whose strides differ from its parameter's."""
    grads = [g for pair in zip(weight_grads, bias_grads, strict=True) for g in pair]
    for p, g in zip(net.parameters(), grads, strict=True):
        p.grad = g if g.stride() == p.stride() else torch.empty_like(p).copy_(g)


class CompiledStep:
    """``ddpg_step(nets, actor_opt, critic_opt, batch, config, imitation_weight)`` with its arithmetic compiled:
    ``step(batch, imitation_weight=None)`` returns what ``ddpg_step`` returns, (6,) or (K, 6), and leaves the
    networks, the targets and the optimisers as it leaves them (to rounding).

    nets: a ``DDPGAgent`` (``stacked=False``: batch (B, ...)) or ``singlib.ensemble.EnsembleNetworks``
    (``stacked=True``: batch (K, B, ...)). The weights are read anew every step, so a ``load_state_dict`` between
    steps is seen. ValueError (one line) where inductor cannot compile here (``check_compilable``)."""

    def __init__(self, nets, actor_opt, critic_opt, config: DDPGConfig, stacked: bool):
        self.nets, self.actor_opt, self.critic_opt = nets, actor_opt, critic_opt
        self.config, self.stacked = config, bool(stacked)
        check_compilable(next(self._layers("actor").parameters()).device)

    def _layers(self, name: str):
        """The layers of network ``name`` (actor, critic, actor_target, critic_target): the stacked module, or the
        single agent's nn.Sequential."""
        net = getattr(self.nets, name)
        return net if self.stacked else net.net

    def __call__(self, batch: Batch, imitation_weight: float | torch.Tensor | None = None) -> torch.Tensor:
        c, stacked = self.config, self.stacked
        cloning = c.method == "bc"
        actor, critic = self._layers("actor"), self._layers("critic")
        with torch.no_grad():
            if cloning:                            # behaviour cloning: the actor half alone
                critic_loss = mean_q = torch.full(batch.reward.shape[:-1], math.nan, device=batch.reward.device)
            else:
                critic_loss, mean_q, weight_grads, bias_grads = _compiled(critic_gradients)(
                    *_weights(critic), *_weights(self._layers("actor_target")),
                    *_weights(self._layers("critic_target")), batch.full_state, batch.action, batch.reward,
                    batch.done, batch.next_actor_obs, batch.next_full_state, float(c.gamma), stacked)
                _set_gradients(critic, weight_grads, bias_grads)
                self.critic_opt.step()
            weight = 1.0 if cloning else c.imitation_weight if imitation_weight is None else imitation_weight
            statistics, weight_grads, bias_grads = _compiled(actor_gradients)(
                *_weights(actor), *_weights(critic), batch.actor_obs, batch.full_state,
                None if c.imitation == "none" else batch.heuristic_action, critic_loss, mean_q,
                torch.as_tensor(weight, dtype=torch.float32, device=batch.actor_obs.device),
                float(c.preactivation_weight),
                float(c.preactivation_threshold), cloning, stacked)
            _set_gradients(actor, weight_grads, bias_grads)
            self.actor_opt.step()
            if not cloning:                        # the targets trail the online networks, as in ddpg_step
                soft_update(self.nets.actor_target, self.nets.actor, c.polyak, c.polyak_convention)
                soft_update(self.nets.critic_target, self.nets.critic, c.polyak, c.polyak_convention)
        return statistics
