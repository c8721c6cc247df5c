"""SB3's PPO update (``PPO.train``) as one compiled call: every epoch and minibatch, the forward
pass, the hand-written gradient, the global-norm clip and Adam, under the rules of
:mod:`slimebot.agents.kernels` (no fast-math, every sum a loop in one fixed order, loops
vectorized across independent outputs only, no BLAS, transcendentals from
:mod:`~slimebot.agents.kernels.numerics`), so that an update gives the same bits on every CPU.

What it computes is :class:`slimebot.agents.fast_ppo.FastUpdate`'s (and ``PPO.train``'s):

- the same samples in the same order: the buffer's flattening
  (:func:`~slimebot.agents.fast_ppo.flat_samples`) and one ``np.random.permutation(n)`` per
  epoch from numpy's global generator, drawn here before the kernel runs; when target_kl
  stops the update early, the generator is put back where the epochs that ran left it;
- the same loss: the clipped surrogate, the value loss (its prediction clipped around the
  old values when ``clip_range_vf`` is set), the entropy bonus, advantage normalisation per
  minibatch (``normalize_advantage``, unbiased std + 1e-8), early stopping when a
  minibatch's approx kl exceeds 1.5 target_kl (before its step, its statistics logged);
- the gradient written out: the heads' (softmax for Discrete, per-button Bernoulli for
  MultiBinary) then each MLP's layers back to front (tanh' = 1 - y^2, ReLU's y > 0);
  ``clip_grad_norm_``'s scale min(1, max_norm / (norm + 1e-6)); Adam as torch's fused CPU
  kernel writes it in float32 (m += (1 - b1)(g - m), v = v b2 + ((1 - b2) g) g,
  p -= (lr / bc1) m / (sqrt(v) / sqrt(bc2) + eps), bc = 1 - b^step in float64);
- the learning-rate and clip schedules, ``_n_updates`` and the ``train/*`` records
  (:func:`~slimebot.agents.fast_ppo.record_train_logs`, FastUpdate's own).

The torch tensors stay the master copy: each :meth:`CompiledUpdate.train` reads the
parameters and Adam's state from the policy and its optimizer and writes both back
(``exp_avg``, ``exp_avg_sq`` and ``step`` created as torch creates them when the optimizer
has none yet), so checkpoints, ``PPO.load``, ``PPO.train`` and ``.learn`` go on from it.

Numbers. Storage is float32 as torch's: parameters, gradients, Adam's state, the layers'
activations; the matrix products accumulate in float32 over their terms in index order
(inputs for a layer's output, samples for a weight's gradient, outputs for an input's
gradient). The per-sample head and loss (softmax, log-probabilities, ratio, entropy,
advantage normalisation, the minibatch means) are float64, rounded to float32 where
torch would hold a tensor (the logits' gradient, the logged statistics); the gradient's
norm is a float64 sum in 16 fixed lanes (element i into lane i % 16, the lanes then added
in order), so it vectorizes without depending on the vector width. Bit for bit SB3's:
the samples and their order, the schedules, ``_n_updates``, explained variance. To float
rounding: everything else (torch sums in MKL's order, in float32), measured in
tests/test_agents_kernels_update.py against ``PPO.train`` after whole updates.

Cost. A Linear layer of n_in x n_out takes 2 n_in n_out FLOPs per sample forward, as many
for its weights' gradient and, past the first layer, as many for its inputs' gradient. The
thesis's nets (1v1: 18-64-64-18 and 18-64-64-1): forward 2 (18.64 + 64.64 + 64.18 + 18.64 +
64.64 + 64) = 22,784 FLOPs, backward 22,784 + 2 (64.64 + 64.18 + 64.64 + 64) = 42,112, so
64.9 kFLOP per sample and 4.15 MFLOP per minibatch of 64, besides the 256 tanh per sample
forward (float64, about 30 FLOPs each), the heads' exp/log and Adam's ~15 FLOPs per parameter.
Measured (:func:`measure`, ``python -m slimebot.agents.kernels.update``, one thread, a 2-core
AMD EPYC with AVX2 shared with other work, load ~3, so +-2x): 0.25-0.43 ms per minibatch of
the thesis preset against FastUpdate's 0.75-1.26 ms in the same run (about 3x), i.e. about
10-16 GFLOP/s over the whole update. Its parts, on that machine: a 64x64 layer's product alone
reaches 40-47 GFLOP/s (four samples share each pass over W); the forward pass's 16,384 tanh
per minibatch cost about 30 us per net, and with the products forward ~50-80 us per net,
backward ~95 us for both: the tanh and the small first and head layers bound it.
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from torch import nn

from slimebot.agents import fast_ppo
from slimebot.agents.kernels.mlp import RELU, TANH, activation_code, dense, dims_of, linear_layers, matmul
from slimebot.agents.kernels.numerics import exp, exp_neg, exp_neg_block, log, log1p
from slimebot.envs.jit import compiled

# The hyperparameters the kernel reads, by position in one float64 array.
(H_LR, H_BETA1, H_BETA2, H_EPS, H_CLIP, H_CLIP_VF, H_ENT, H_VF, H_MAX_NORM, H_TARGET_KL) = range(10)
N_HYPER = 10
N_STATS = 5  # per minibatch: policy loss, clip fraction, value loss, entropy loss, approx kl
_LANES = 16  # the gradient norm's partial sums


def supports(ppo: PPO) -> bool:
    """Whether :class:`CompiledUpdate` computes this PPO's update (else FastUpdate or ``ppo.train``)."""
    if not fast_ppo.supports(ppo):  # an MLP policy, Discrete or MultiBinary actions, tanh/ReLU, plain Adam
        return False
    policy, optimizer = ppo.policy, ppo.policy.optimizer
    extractor = policy.mlp_extractor
    try:
        codes = {activation_code(extractor.policy_net), activation_code(extractor.value_net)}
    except ValueError:
        return False
    layers = _layers(policy)
    params = list(policy.parameters())
    group = optimizer.param_groups[0]
    return (
        len(codes) == 1
        and isinstance(ppo.observation_space, spaces.Box)
        and (not isinstance(ppo.action_space, spaces.MultiBinary) or len(ppo.action_space.shape) == 1)
        and all(isinstance(m, (nn.Linear, nn.Tanh, nn.ReLU)) for m in [*extractor.policy_net, *extractor.value_net])
        and {id(p) for p in params} == {id(t) for m in layers for t in (m.weight, m.bias) if t is not None}
        and all(m.bias is not None for m in layers)
        and all(p.dtype == torch.float32 and p.device.type == "cpu" for p in params)
        and len(optimizer.param_groups) == 1 and [id(p) for p in group["params"]] == [id(p) for p in params]
        and not group["maximize"] and not group.get("decoupled_weight_decay", False)
        and not group.get("differentiable", False) and not group.get("capturable", False)
        and not isinstance(group["lr"], torch.Tensor)
    )


def _layers(policy) -> list[nn.Linear]:
    """The actor's Linear layers, then the critic's: the kernel's parameter order."""
    extractor = policy.mlp_extractor
    return linear_layers(extractor.policy_net, policy.action_net) + linear_layers(extractor.value_net, policy.value_net)


class CompiledUpdate:
    """``ppo.train()`` for a PPO that :func:`supports` it, in one compiled call (see the module docstring).

    Build it once per PPO (it keeps the kernel's buffers) and call :meth:`train` where
    ``ppo.train()`` would be called; the PPO's policy, optimizer and logger are read and
    written as ``PPO.train`` leaves them.
    """

    def __init__(self, ppo: PPO):
        if not supports(ppo):
            raise ValueError("CompiledUpdate computes MlpPolicy's update with Discrete or MultiBinary actions, "
                             "tanh or ReLU layers and plain Adam only: use FastUpdate or ppo.train() for this policy")
        self.ppo = ppo
        policy = ppo.policy
        self.discrete = isinstance(ppo.action_space, spaces.Discrete)
        self.act = activation_code(policy.mlp_extractor.policy_net)
        self.actor_dims = dims_of(linear_layers(policy.mlp_extractor.policy_net, policy.action_net))
        self.critic_dims = dims_of(linear_layers(policy.mlp_extractor.value_net, policy.value_net))
        self.params = list(policy.parameters())  # the optimizer's order
        self.to_torch = _kernel_to_torch_index(_layers(policy), self.params)
        size = len(self.to_torch)
        self.flat = np.empty(size, np.float32)  # parameters, Adam's m and v, in the kernel's layout
        self.exp_avg = np.empty(size, np.float32)
        self.exp_avg_sq = np.empty(size, np.float32)
        self.scratch: tuple[int, tuple[np.ndarray, ...]] | None = None  # the kernel's buffers, sized at the first train()
        self.hyper = np.empty(N_HYPER, np.float64)
        self.drawn: np.ndarray | None = None  # the next train()'s permutations, where draw() made them ahead

    def draw(self) -> None:
        """Make the next :meth:`train`'s draws from numpy's global generator now.

        Several PPOs' updates can then run at once (the kernel releases the GIL) with the
        generator drawn in the order one update after another draws it: each PPO's
        ``draw()`` in turn, then their ``train()`` calls in any order or together. Only
        without target_kl: an early stop puts the generator back, which must happen before
        the next PPO draws."""
        if self.ppo.target_kl is not None:
            raise ValueError("draw() ahead of train() needs target_kl None: an early stop rewinds numpy's generator")
        buffer = self.ppo.rollout_buffer
        self.drawn, _ = self._permutations(buffer.buffer_size * buffer.n_envs)

    def _permutations(self, n: int) -> tuple[np.ndarray, list]:
        """RolloutBuffer.get's draws, one per epoch, and (with target_kl) the generator's state after each."""
        perms = np.empty((self.ppo.n_epochs, n), np.int64)
        states = []
        for epoch in range(self.ppo.n_epochs):
            perms[epoch] = np.random.permutation(n)
            if self.ppo.target_kl is not None:
                states.append(np.random.get_state())
        return perms, states

    def _scratch(self, batch: int, obs_dim: int) -> tuple:
        """The kernel's buffers for minibatches of ``batch`` (kept while the batch size stays)."""
        if self.scratch is None or self.scratch[0] != batch:
            actor, critic, size = self.actor_dims, self.critic_dims, len(self.to_torch)
            self.scratch = (batch, (
                np.zeros((len(actor), batch, actor.max()), np.float32),  # the actor's inputs and outputs
                np.zeros((len(critic), batch, critic.max()), np.float32),  # the critic's
                np.zeros((2, batch, actor.max()), np.float32),  # the gradients of the actor's layers' outputs
                np.zeros((2, batch, critic.max()), np.float32),  # the critic's
                np.zeros((2, batch, actor[-1]), np.float64),  # the head's probabilities, and its e^'s scratch
                np.zeros((8, batch), np.float64),  # per-sample terms of the loss
                np.zeros(size, np.float32),  # the gradient
                np.zeros(size, np.float32),  # the weights as [out, in]
            ))
        return self.scratch[1]

    def train(self) -> None:
        ppo, policy, buffer = self.ppo, self.ppo.policy, self.ppo.rollout_buffer
        policy.set_training_mode(True)
        ppo._update_learning_rate(policy.optimizer)
        schedule: Any = ppo.clip_range  # SB3 types it float; after _setup_model it is a schedule
        clip_range = schedule(ppo._current_progress_remaining)
        schedule_vf: Any = ppo.clip_range_vf
        clip_range_vf = None if schedule_vf is None else schedule_vf(ppo._current_progress_remaining)
        group = policy.optimizer.param_groups[0]

        data = fast_ppo.flat_samples(buffer)
        n, obs_dim = len(data), buffer.observations.shape[1]
        # The draws are made before the kernel runs (here, or by draw() ahead); where target_kl
        # stops it early, the generator goes back to where the epochs that ran leave it.
        perms, states = (self.drawn, []) if self.drawn is not None else self._permutations(n)
        self.drawn = None
        assert perms.shape == (ppo.n_epochs, n), "draw() was made for another buffer"

        step = self._read_state()
        h = self.hyper
        h[H_LR], (h[H_BETA1], h[H_BETA2]), h[H_EPS] = group["lr"], group["betas"], group["eps"]
        h[H_CLIP] = clip_range
        h[H_CLIP_VF] = -1.0 if clip_range_vf is None else clip_range_vf
        h[H_ENT], h[H_VF], h[H_MAX_NORM] = ppo.ent_coef, ppo.vf_coef, ppo.max_grad_norm
        h[H_TARGET_KL] = -1.0 if ppo.target_kl is None else ppo.target_kl
        n_minibatches = ppo.n_epochs * -(-n // ppo.batch_size)
        stats = np.zeros((n_minibatches, N_STATS), np.float32)
        done, epochs, kl_first, step = update(
            data, obs_dim, perms, ppo.batch_size, self.discrete, bool(ppo.normalize_advantage), self.act,
            self.actor_dims, self.critic_dims, self.flat, self.exp_avg, self.exp_avg_sq, step, h, stats,
            *self._scratch(ppo.batch_size, obs_dim))
        if epochs < ppo.n_epochs and states:
            np.random.set_state(states[epochs - 1])
        ppo._n_updates += epochs
        self._write_state(step)
        fast_ppo.record_train_logs(ppo, stats[:done], kl_first, clip_range, clip_range_vf)

    # --- the torch side: parameters and Adam's state in and out ------------------------
    def _read_state(self) -> int:
        """Copy the parameters and Adam's state into the kernel's arrays; Adam's step count."""
        self.flat[:] = _gather(self.params, self.to_torch)
        state = self.ppo.policy.optimizer.state
        if not state.get(self.params[0]):
            self.exp_avg[:] = 0.0
            self.exp_avg_sq[:] = 0.0
            return 0
        states = [state[p] for p in self.params]
        steps = {float(s["step"]) for s in states}
        if len(steps) != 1:
            raise ValueError(f"the optimizer's parameters are at different Adam steps {sorted(steps)}: "
                             "CompiledUpdate steps them together; use ppo.train() for this optimizer")
        self.exp_avg[:] = _gather([s["exp_avg"] for s in states], self.to_torch)
        self.exp_avg_sq[:] = _gather([s["exp_avg_sq"] for s in states], self.to_torch)
        return int(steps.pop())

    @torch.no_grad()
    def _write_state(self, step: int) -> None:
        """Write the parameters and Adam's state (created as ``Adam`` creates it, if new) back to torch."""
        optimizer = self.ppo.policy.optimizer
        fused = optimizer.param_groups[0]["fused"]
        for p in self.params:
            state = optimizer.state[p]
            if not state:  # Adam._init_group's lazy initialisation
                state["step"] = (torch.zeros((), dtype=torch.float32, device=p.device) if fused
                                 else torch.tensor(0.0, dtype=torch.get_default_dtype(), device="cpu"))
                state["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
                state["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
            state["step"].fill_(step)
        _scatter(self.flat, self.to_torch, self.params)
        _scatter(self.exp_avg, self.to_torch, [optimizer.state[p]["exp_avg"] for p in self.params])
        _scatter(self.exp_avg_sq, self.to_torch, [optimizer.state[p]["exp_avg_sq"] for p in self.params])


def _kernel_to_torch_index(layers: Sequence[nn.Linear], params: Sequence[torch.Tensor]) -> np.ndarray:
    """For each element of the kernel's flat layout (per layer W^T [in, out] then b), its index
    in the torch parameters' concatenation (in ``params``' order, each row-major)."""
    offsets, at = {}, 0
    for p in params:
        offsets[id(p)] = at
        at += p.numel()
    index = []
    for m in layers:
        n_out, n_in = m.weight.shape
        index.append((offsets[id(m.weight)] + np.arange(n_out * n_in).reshape(n_out, n_in).T).ravel())
        index.append(offsets[id(m.bias)] + np.arange(n_out))
    return np.concatenate(index)


def _gather(tensors: Sequence[torch.Tensor], to_torch: np.ndarray) -> np.ndarray:
    return np.concatenate([t.detach().numpy().ravel() for t in tensors])[to_torch]


def _scatter(flat: np.ndarray, to_torch: np.ndarray, tensors: Sequence[torch.Tensor]) -> None:
    joined = np.empty_like(flat)
    joined[to_torch] = flat
    at = 0
    for t in tensors:
        t.copy_(torch.from_numpy(joined[at:at + t.numel()]).view_as(t))
        at += t.numel()


# --- the kernel -------------------------------------------------------------------------
# Each network's buffers: ``acts`` [layers + 1, B, widest] holds its input (the minibatch's
# observations), each hidden layer's output and the head's output, row i a sample, in its
# first columns; ``grads`` [2, B, widest] the gradients of two successive layers' outputs in
# turn, slot 0 the head's. Whole C-contiguous arrays indexed directly, so every inner loop
# has unit stride and vectorizes.
@compiled
def update(data, obs_dim, perms, batch_size, discrete, normalize, act, actor_dims, critic_dims,
           params, exp_avg, exp_avg_sq, step, hyper, stats,
           actor_acts, critic_acts, actor_grads, critic_grads, head, terms, grad, w_out_in):
    """A whole update: ``perms`` [epochs, n] orders the samples ``data`` [n, obs + action + 4]
    (:func:`~slimebot.agents.fast_ppo.flat_samples`' rows) of each epoch; ``params``,
    ``exp_avg``, ``exp_avg_sq`` (the kernel's layout: actor then critic) are updated in place
    and each minibatch's statistics written to ``stats``.

    Returns (minibatches run, epochs run, the last epoch's first minibatch, Adam's step)."""
    n = data.shape[0]
    actor_size = _n_params(actor_dims)
    target_kl = hyper[H_TARGET_KL]
    n_actor = actor_dims.shape[0] - 1
    n_critic = critic_dims.shape[0] - 1
    done = 0
    kl_first = 0
    for epoch in range(perms.shape[0]):
        kl_first = done
        for start in range(0, n, batch_size):
            b = min(batch_size, n - start)
            rows = perms[epoch, start:start + b]
            for i in range(b):
                for k in range(obs_dim):
                    actor_acts[0, i, k] = data[rows[i], k]
                    critic_acts[0, i, k] = data[rows[i], k]
            _forward(actor_acts, params, 0, actor_dims, act, b)
            _forward(critic_acts, params, actor_size, critic_dims, act, b)
            _loss(data, rows, obs_dim, discrete, normalize, hyper, actor_acts[n_actor], critic_acts[n_critic],
                  actor_grads[0], critic_grads[0], b, actor_dims[n_actor], head[0], head[1], terms, stats[done])
            done += 1
            if target_kl >= 0.0 and stats[done - 1, 4] > np.float32(1.5 * target_kl):
                return done, epoch + 1, kl_first, step  # SB3 stops before this minibatch's step
            _backward(actor_acts, actor_grads, params, w_out_in, 0, actor_dims, act, b, grad)
            _backward(critic_acts, critic_grads, params, w_out_in, actor_size, critic_dims, act, b, grad)
            _clip_grad_norm(grad, hyper[H_MAX_NORM])
            step += 1
            _adam(params, grad, exp_avg, exp_avg_sq, step, hyper)
    return done, perms.shape[0], kl_first, step


@compiled
def _n_params(dims):
    """mlp.size_of, compiled."""
    size = 0
    for layer in range(dims.shape[0] - 1):
        size += dims[layer] * dims[layer + 1] + dims[layer + 1]
    return size


@compiled
def _forward(acts, params, at, dims, act, b):
    """The network's layers into ``acts`` (its slot 0 the inputs) for the first b rows: the
    layers of :func:`mlp.forward`, so the same bits."""
    n_layers = dims.shape[0] - 1
    for layer in range(n_layers):
        at = dense(acts[layer], params, at, dims[layer], dims[layer + 1], act if layer < n_layers - 1 else -1,
                   acts[layer + 1], b)


@compiled
def _loss(data, rows, obs_dim, discrete, normalize, hyper, logits, values, grad_logits, grad_values, b, n_actions,
          probs, exp_scratch, terms, stats):
    """The minibatch's loss statistics into ``stats``, and d(loss)/d(logits) and d(loss)/d(values)
    into ``grad_logits`` and ``grad_values`` (float32, as torch holds them): the first b rows of
    each. Per-sample work in float64."""
    n_out = n_actions
    act_col = obs_dim
    n_act = 1 if discrete else n_out
    col = obs_dim + n_act  # old value, old log-prob, advantage, return
    clip = hyper[H_CLIP]
    clip_vf = hyper[H_CLIP_VF]
    ent_coef = hyper[H_ENT]
    adv = terms[0]
    log_prob = terms[1]
    entropy = terms[2]
    lse = terms[3]  # Discrete: max + log-sum-exp of the logits
    # advantages, normalised over the minibatch (torch's unbiased std)
    mean = 0.0
    for i in range(b):
        adv[i] = np.float64(data[rows[i], col + 2])
        mean += adv[i]
    if normalize and b > 1:
        mean /= b
        var = 0.0
        for i in range(b):
            var += (adv[i] - mean) * (adv[i] - mean)
        std = np.sqrt(var / (b - 1))
        for i in range(b):
            adv[i] = (adv[i] - mean) / (std + 1e-8)
    # the head: log-probability of the taken action and entropy, per sample
    if discrete:  # each sample's e^(l - max), every sample and action as one block (the same bits)
        flat, width = probs.reshape(probs.size), probs.shape[1]
        for i in range(b):
            m = np.float64(logits[i, 0])
            for j in range(1, n_out):
                m = max(m, np.float64(logits[i, j]))
            lse[i] = m  # the max until the log-sum-exp below
            for j in range(n_out):
                flat[i * width + j] = m - np.float64(logits[i, j])
        exp_neg_block(flat, flat, exp_scratch.reshape(exp_scratch.size), b * width)
    for i in range(b):
        r = rows[i]
        if discrete:
            m = lse[i]
            s = 0.0
            for j in range(n_out):
                s += probs[i, j]
            shift = m + log(s)
            h = 0.0
            for j in range(n_out):
                probs[i, j] /= s
                h -= probs[i, j] * (np.float64(logits[i, j]) - shift)
            lse[i] = shift
            log_prob[i] = np.float64(logits[i, int(data[r, act_col])]) - shift
            entropy[i] = h
        else:
            lp = 0.0
            h = 0.0
            for j in range(n_out):
                z = np.float64(logits[i, j])
                e = exp_neg(abs(z))
                p = 1.0 / (1.0 + e) if z >= 0.0 else e / (1.0 + e)
                softplus = max(z, 0.0) + log1p(e)
                probs[i, j] = p
                lp -= softplus - z * np.float64(data[r, act_col + j])
                h += softplus - z * p
            log_prob[i] = lp
            entropy[i] = h
    # the loss's terms and their gradient with respect to log_prob and the value
    pg = 0.0
    clipped = 0.0
    value_loss = 0.0
    ent = 0.0
    kl = 0.0
    grad_lp = terms[4]
    grad_v = terms[5]
    for i in range(b):
        r = rows[i]
        log_ratio = log_prob[i] - np.float64(data[r, col + 1])
        ratio = exp(log_ratio)
        surrogate = adv[i] * ratio
        clipped_surrogate = adv[i] * min(max(ratio, 1.0 - clip), 1.0 + clip)
        pg -= min(surrogate, clipped_surrogate)
        clipped += 1.0 if abs(ratio - 1.0) > clip else 0.0
        kl += (ratio - 1.0) - log_ratio
        ent -= entropy[i]
        # the branch min() takes carries the gradient (both, the same, where they are equal)
        grad_lp[i] = surrogate * (-1.0 / b) if surrogate <= clipped_surrogate else 0.0
        v = np.float64(values[i, 0])
        old_v = np.float64(data[r, col])
        in_range = 1.0
        if clip_vf >= 0.0:
            delta = v - old_v
            v = old_v + min(max(delta, -clip_vf), clip_vf)
            in_range = 1.0 if abs(delta) <= clip_vf else 0.0
        err = v - np.float64(data[r, col + 3])
        value_loss += err * err
        grad_v[i] = err * (hyper[H_VF] * 2.0 / b) * in_range
    stats[0] = np.float32(pg / b)
    stats[1] = np.float32(clipped / b)
    stats[2] = np.float32(value_loss / b)
    stats[3] = np.float32(ent / b)
    stats[4] = np.float32(kl / b)
    # d(loss)/d(logits): Discrete onehot(a) - p for log_prob, p (log p + H) for -entropy;
    # MultiBinary (a - p) per button, z p (1 - p)
    ent_scale = ent_coef / b
    for i in range(b):
        g = grad_lp[i]
        r = rows[i]
        if discrete:
            a = int(data[r, act_col])
            for j in range(n_out):
                d = -g * probs[i, j]
                if j == a:
                    d += g
                if ent_coef != 0.0:
                    d += ent_scale * probs[i, j] * ((np.float64(logits[i, j]) - lse[i]) + entropy[i])
                grad_logits[i, j] = np.float32(d)
        else:
            for j in range(n_out):
                p = probs[i, j]
                z = np.float64(logits[i, j])
                d = g * (np.float64(data[r, act_col + j]) - p)
                if ent_coef != 0.0:
                    d += ent_scale * z * p * (1.0 - p)
                grad_logits[i, j] = np.float32(d)
        grad_values[i, 0] = np.float32(grad_v[i])


@compiled
def _backward(acts, grads, params, w_out_in, at, dims, act, b, grad):
    """d(loss)/d(each weight and bias) of one network (its parameters at ``at``) into ``grad``
    (the same layout), from d(loss)/d(its output) in ``grads[0]`` and its layers' outputs
    ``acts``. ``w_out_in`` receives each layer's W [out, in] (torch's layout), so that the
    inputs' gradient g @ W runs over the inputs innermost, as the forward pass does."""
    n_layers = dims.shape[0] - 1
    end = at + _n_params(dims)
    slot = 0
    for layer in range(n_layers - 1, -1, -1):
        n_in = dims[layer]
        n_out = dims[layer + 1]
        end -= n_in * n_out + n_out
        w_at = end  # this layer's W^T [n_in, n_out], then its bias
        # d/dW^T[k, j] = sum over the samples i, in order, of x[i, k] g[i, j]; d/db[j] = sum of g[i, j]
        grad_w = grad[w_at:w_at + n_in * n_out].reshape((n_in, n_out))
        grad_b = grad[w_at + n_in * n_out:w_at + n_in * n_out + n_out]
        for k in range(n_in):
            for j in range(n_out):
                grad_w[k, j] = np.float32(0.0)
        for j in range(n_out):
            grad_b[j] = np.float32(0.0)
        i = 0
        while i + 4 <= b:
            for k in range(n_in):
                x0 = acts[layer, i, k]
                x1 = acts[layer, i + 1, k]
                x2 = acts[layer, i + 2, k]
                x3 = acts[layer, i + 3, k]
                for j in range(n_out):
                    grad_w[k, j] = (((grad_w[k, j] + x0 * grads[slot, i, j]) + x1 * grads[slot, i + 1, j])
                                    + x2 * grads[slot, i + 2, j]) + x3 * grads[slot, i + 3, j]
            i += 4
        for i in range(i, b):
            for k in range(n_in):
                xk = acts[layer, i, k]
                for j in range(n_out):
                    grad_w[k, j] += xk * grads[slot, i, j]
        for i in range(b):
            for j in range(n_out):
                grad_b[j] += grads[slot, i, j]
        if layer == 0:  # the observations' gradient is never needed
            break
        # d/dx = g @ W, then through the activation: tanh' = 1 - y^2, ReLU's y > 0
        w_t = params[w_at:w_at + n_in * n_out].reshape((n_in, n_out))
        w = w_out_in[w_at:w_at + n_in * n_out].reshape((n_out, n_in))
        for j in range(n_out):
            for k in range(n_in):
                w[j, k] = w_t[k, j]
        matmul(grads[slot], w, grads[1 - slot], b, n_out, n_in)
        slot = 1 - slot
        if act == TANH:
            for i in range(b):
                for k in range(n_in):
                    y = acts[layer, i, k]
                    grads[slot, i, k] = grads[slot, i, k] * (np.float32(1.0) - y * y)
        elif act == RELU:
            for i in range(b):
                for k in range(n_in):
                    if not acts[layer, i, k] > np.float32(0.0):
                        grads[slot, i, k] = np.float32(0.0)


@compiled
def _clip_grad_norm(grad, max_norm):
    """clip_grad_norm_: scale by max_norm / (norm + 1e-6) where that is below 1. The norm's
    sum runs in _LANES fixed partial sums (element i into lane i % _LANES), then the lanes in order."""
    lanes = np.zeros(_LANES, np.float64)
    n = grad.shape[0]
    full = n - n % _LANES
    for start in range(0, full, _LANES):
        for lane in range(_LANES):
            g = np.float64(grad[start + lane])
            lanes[lane] += g * g
    total = 0.0
    for lane in range(_LANES):
        total += lanes[lane]
    for i in range(full, n):
        g = np.float64(grad[i])
        total += g * g
    scale = max_norm / (np.sqrt(total) + 1e-6)
    if scale < 1.0:
        s = np.float32(scale)
        for i in range(n):
            grad[i] = grad[i] * s


@compiled
def _power(base, n):
    """base ** n for an integer n >= 0, by squaring (float64 multiplies only)."""
    result = 1.0
    while n > 0:
        if n & 1:
            result *= base
        base *= base
        n >>= 1
    return result


@compiled
def _adam(params, grad, exp_avg, exp_avg_sq, step, hyper):
    """One Adam step (torch's fused CPU kernel's formula, float32, its scalars from float64)."""
    beta1 = hyper[H_BETA1]
    beta2 = hyper[H_BETA2]
    step_size = np.float32(hyper[H_LR] / (1.0 - _power(beta1, step)))
    bc2_sqrt = np.float32(np.sqrt(1.0 - _power(beta2, step)))
    c1 = np.float32(1.0 - beta1)
    c2 = np.float32(1.0 - beta2)
    b2 = np.float32(beta2)
    eps = np.float32(hyper[H_EPS])
    for i in range(params.shape[0]):
        g = grad[i]
        m = exp_avg[i] + c1 * (g - exp_avg[i])
        v = exp_avg_sq[i] * b2 + c2 * g * g
        exp_avg[i] = m
        exp_avg_sq[i] = v
        params[i] = params[i] - step_size * m / (np.sqrt(v) / bc2_sqrt + eps)


# --- measuring --------------------------------------------------------------------------
def measure(mode: str = "1v1", repeats: int = 3) -> dict[str, float]:
    """Milliseconds per minibatch of the ``thesis`` preset's update (4096 samples, minibatches
    of 64, 4 epochs), FastUpdate's and this kernel's, on one thread, from the same buffer."""
    from slimebot.agents.config import JobConfig
    from slimebot.agents.learners import make_learners
    from slimebot.envs.core import OBS_DIM

    torch.set_num_threads(1)
    config = JobConfig.from_dict({"name": "measure", "total_steps": 10**6, "mode": mode})
    torch.manual_seed(0)
    ppo = make_learners(config, OBS_DIM[mode])[0].ppo
    buffer = ppo.rollout_buffer
    rng = np.random.default_rng(0)
    for _ in range(buffer.buffer_size):
        obs = rng.normal(size=(buffer.n_envs, OBS_DIM[mode])).astype(np.float32)
        with torch.no_grad():
            actions, values, log_probs = ppo.policy(torch.as_tensor(obs))
        buffer.add(obs, actions.numpy(), rng.normal(size=buffer.n_envs).astype(np.float32),
                   np.zeros(buffer.n_envs, np.float32), values, log_probs)
    buffer.compute_returns_and_advantage(last_values=torch.zeros(buffer.n_envs), dones=np.zeros(buffer.n_envs))
    saved = {k: v.clone() for k, v in ppo.policy.state_dict().items()}
    minibatches = ppo.n_epochs * -(-buffer.buffer_size * buffer.n_envs // ppo.batch_size)
    result: dict[str, float] = {"minibatches": minibatches}
    for name, update in (("fast_ppo_ms", fast_ppo.FastUpdate(ppo)), ("compiled_ms", CompiledUpdate(ppo))):
        best = float("inf")
        for _ in range(repeats + 1):  # the first: compiling and warming up
            ppo.policy.load_state_dict(saved)
            start = time.perf_counter()
            update.train()
            best = min(best, time.perf_counter() - start)
        result[name] = best * 1e3 / minibatches
    return result


if __name__ == "__main__":
    for mode in ("1v1", "2v2"):
        print(mode, measure(mode))
