"""SB3's PPO update (``PPO.train``) in a few large tensor operations, for the policies a job builds.

At a job's minibatch sizes (64 to 512 samples) SB3's update costs a fixed ~2.5 ms per
minibatch, most of it Python and op dispatch: a ``torch.distributions`` object, two
module trees, autograd's graph, ``clip_grad_norm_``'s per-parameter loop. The work itself
(two 64-64 MLPs) is a few hundred microseconds. :class:`FastUpdate` computes the same loss
on the same minibatches and writes its gradient by hand:

- the same samples in the same order: the rollout buffer's own flattening and one
  ``np.random.permutation`` per epoch from numpy's global generator, as
  ``RolloutBuffer.get`` draws it, so the job's random stream is unchanged;
- the same loss: the clipped surrogate, the value loss (clipped around the old values
  when ``clip_range_vf`` is set), the entropy bonus, advantage normalisation per
  minibatch when ``normalize_advantage`` is on, early stopping at ``target_kl``;
- its gradient written out (the chain rule through the heads and the MLPs, a dozen
  matrix products) straight into one flat buffer that the parameters' ``.grad`` views:
  the global-norm clip is one norm and one multiply, then the policy's own Adam steps
  (its fused kernel called as ``Adam.step`` calls it, without the Python around it), so
  its state is the optimizer's and checkpoints and ``PPO.load`` see nothing new;
- the same logged values (``train/*``), from the same per-minibatch statistics.

What is bit for bit SB3's: the samples and their order, the advantage normalisation,
the optimizer (its ``step``), the learning rate and clip schedules, ``n_updates`` and the
explained variance. What agrees to float rounding: the forward pass (``log_softmax``
for ``logits - logsumexp``), the hand-written gradient (products in another order than
autograd's) and the gradient's norm (one norm over all parameters for the per-parameter
norms' norm); tests/test_agents_fast_ppo.py holds the parameters after whole updates to
1e-6 of SB3's ``PPO.train`` on the same buffer.

Other policies (gSDE, custom extractors or activations) use ``PPO.train`` itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.utils import explained_variance
from torch import nn

from slimebot.agents.fast_policy import supports as sampler_supports

# The activations whose derivative is written here, as a function of their output.
_ACTIVATION_BACKWARD: dict[type, Callable[[torch.Tensor, torch.Tensor], torch.Tensor]] = {
    nn.Tanh: torch.ops.aten.tanh_backward,  # grad * (1 - y**2)
    nn.ReLU: lambda grad, y: torch.ops.aten.threshold_backward(grad, y, 0),  # grad * (y > 0)
}
# The buffer's arrays, in the order RolloutBuffer.get flattens them.
_BUFFER_ARRAYS = ("observations", "actions", "values", "log_probs", "advantages", "returns")


def supports(ppo: PPO) -> bool:
    """Whether :class:`FastUpdate` computes this PPO's update (else use ``ppo.train``)."""
    policy = ppo.policy
    if not sampler_supports(policy):  # an MLP policy of a job's shape
        return False
    layers = [*policy.mlp_extractor.policy_net, *policy.mlp_extractor.value_net]
    defaults = policy.optimizer.defaults
    return (
        isinstance(ppo.action_space, (spaces.Discrete, spaces.MultiBinary))
        and all(isinstance(m, nn.Linear) or type(m) in _ACTIVATION_BACKWARD for m in layers)
        and isinstance(policy.optimizer, torch.optim.Adam) and not defaults["amsgrad"] and defaults["weight_decay"] == 0
    )


def flat_samples(buffer) -> np.ndarray:
    """Every sample of a rollout buffer as one float32 row [obs, action, value, log-prob,
    advantage, return], in the buffer's order once ``RolloutBuffer.get`` has flattened it
    (done here as it does it: the flattening draws nothing, so doing it before the epochs'
    permutations changes nothing)."""
    if not buffer.generator_ready:
        for name in _BUFFER_ARRAYS:
            setattr(buffer, name, buffer.swap_and_flatten(getattr(buffer, name)))
        buffer.generator_ready = True
    n = buffer.buffer_size * buffer.n_envs
    return np.concatenate([getattr(buffer, name).reshape(n, -1) for name in _BUFFER_ARRAYS], axis=1, dtype=np.float32)


def record_train_logs(ppo: PPO, stats: np.ndarray, kl_first: int, clip_range: float,
                      clip_range_vf: float | None) -> None:
    """Log an update's ``train/*`` values as ``PPO.train`` logs them, from its minibatches'
    statistics ``stats`` [minibatches, 5] (float32: policy loss, clip fraction, value loss,
    entropy loss, approx kl, in the order they ran, a target_kl stop's minibatch included);
    ``kl_first`` is the last epoch's first minibatch (train/approx_kl is that epoch's mean)."""
    pg, clip_fraction, value_loss, entropy_loss, _ = (list(col) for col in stats.astype(np.float64).T)
    pg_t, _, vl_t, el_t, _ = torch.from_numpy(np.array(stats[-1], dtype=np.float32)).unbind()
    loss = pg_t + ppo.ent_coef * el_t + ppo.vf_coef * vl_t
    buffer = ppo.rollout_buffer
    explained_var = explained_variance(buffer.values.flatten(), buffer.returns.flatten())
    logger = ppo.logger
    logger.record("train/entropy_loss", np.mean(entropy_loss))
    logger.record("train/policy_gradient_loss", np.mean(pg))
    logger.record("train/value_loss", np.mean(value_loss))
    logger.record("train/approx_kl", np.mean(np.ascontiguousarray(stats[kl_first:, 4], dtype=np.float32)))
    logger.record("train/clip_fraction", np.mean(clip_fraction))
    logger.record("train/loss", loss.item())
    logger.record("train/explained_variance", explained_var)
    logger.record("train/n_updates", ppo._n_updates, exclude="tensorboard")
    logger.record("train/clip_range", clip_range)
    if clip_range_vf is not None:
        logger.record("train/clip_range_vf", clip_range_vf)


class _MLP:
    """One of the policy's two networks: its hidden layers (SB3's MlpExtractor: each Linear
    followed by its activation), then its head."""

    def __init__(self, layers: nn.Module, head: nn.Module):
        if not isinstance(head, nn.Linear):
            raise ValueError(f"FastUpdate needs a Linear head, got {type(head).__name__}")
        linears = [m for m in layers.children() if isinstance(m, nn.Linear)] + [head]
        self.weights = [m.weight for m in linears]
        self.biases = [m.bias for m in linears]
        self.backward_fns = [_ACTIVATION_BACKWARD[type(m)] for m in layers.children() if not isinstance(m, nn.Linear)]
        self.activations = [m for m in layers.children() if not isinstance(m, nn.Linear)]

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """The head's output and every layer's input (what the gradient needs)."""
        inputs = [x]
        for w, b, act in zip(self.weights, self.biases, self.activations):
            x = act.forward(F.linear(x, w, b))
            inputs.append(x)
        return F.linear(x, self.weights[-1], self.biases[-1]), inputs

    def backward(self, grad_out: torch.Tensor, inputs: list[torch.Tensor], grads: dict) -> None:
        """Write d(loss)/d(each weight and bias) into ``grads`` (views of the flat buffer)."""
        for k in range(len(self.weights) - 1, -1, -1):
            w = self.weights[k]
            torch.mm(grad_out.t(), inputs[k], out=grads[w])
            torch.sum(grad_out, dim=0, out=grads[self.biases[k]])
            if k:  # the observations need no gradient
                grad_out = self.backward_fns[k - 1](grad_out.mm(w), inputs[k])


class FastUpdate:
    """``ppo.train()`` for a PPO that :func:`supports` it (see the module docstring)."""

    def __init__(self, ppo: PPO):
        if not supports(ppo):
            raise ValueError("FastUpdate computes MlpPolicy's update with Discrete or MultiBinary actions, "
                             "Tanh or ReLU layers and Adam only")
        self.ppo = ppo
        policy = ppo.policy
        self.discrete = isinstance(ppo.action_space, spaces.Discrete)
        self.actor = _MLP(policy.mlp_extractor.policy_net, policy.action_net)
        self.critic = _MLP(policy.mlp_extractor.value_net, policy.value_net)
        self.params = list(policy.parameters())
        self.flat_grad = torch.zeros(sum(p.numel() for p in self.params))
        self.grad_views, offset = {}, 0
        for p in self.params:
            self.grad_views[p] = self.flat_grad[offset:offset + p.numel()].view_as(p)
            offset += p.numel()
        self._adam: _AdamState | None = None  # gathered at each update's first step (the state may have been loaded)

    @torch.no_grad()  # the gradient is written by hand: autograd records nothing
    def train(self) -> None:
        ppo, policy, buffer = self.ppo, self.ppo.policy, self.ppo.rollout_buffer
        policy.set_training_mode(True)
        ppo._update_learning_rate(policy.optimizer)
        schedule: Any = ppo.clip_range  # SB3 types it float; after _setup_model it is a schedule
        clip_range = schedule(ppo._current_progress_remaining)
        schedule_vf: Any = ppo.clip_range_vf
        clip_range_vf = None if schedule_vf is None else schedule_vf(ppo._current_progress_remaining)
        for p in self.params:  # zero_grad(set_to_none) or autograd may have replaced them
            p.grad = self.grad_views[p]
        self._adam = None

        n = buffer.buffer_size * buffer.n_envs
        data = torch.from_numpy(flat_samples(buffer))
        obs_dim, act_dim = buffer.observations.shape[1], buffer.actions.shape[1]
        stats: list[list[torch.Tensor]] = []  # per minibatch: policy loss, clip fraction, value loss, entropy loss, approx kl
        kl_first = 0  # the first minibatch of the last epoch (train/approx_kl is that epoch's mean)
        continue_training = True
        for epoch in range(ppo.n_epochs):
            indices = np.random.permutation(n)  # RolloutBuffer.get's draw, once per epoch
            kl_first = len(stats)
            for start in range(0, n, ppo.batch_size):
                batch = torch.index_select(data, 0, torch.from_numpy(indices[start:start + ppo.batch_size]))
                mb_stats, kl = self._step(batch, obs_dim, act_dim, clip_range, clip_range_vf)
                stats.append(mb_stats)
                if kl is not None:  # early stop before this minibatch's step (SB3's target_kl)
                    continue_training = False
                    break
            ppo._n_updates += 1
            if not continue_training:
                break

        record_train_logs(ppo, torch.stack([torch.stack(s) for s in stats]).numpy(), kl_first, clip_range, clip_range_vf)

    def _step(self, batch: torch.Tensor, obs_dim: int, act_dim: int, clip_range: float,
              clip_range_vf: float | None) -> tuple[list[torch.Tensor], torch.Tensor | None]:
        """One minibatch: the loss's statistics, its gradient, the clip and Adam's step.

        Returns the statistics and, when ``target_kl`` stops the update here, the kl.
        """
        ppo = self.ppo
        obs = batch[:, :obs_dim]
        actions = batch[:, obs_dim:obs_dim + act_dim]
        old_values, old_log_prob, advantages, returns = batch[:, obs_dim + act_dim:].unbind(1)
        size = len(batch)

        logits, actor_inputs = self.actor.forward(obs)
        values, critic_inputs = self.critic.forward(obs)
        values = values.flatten()
        if self.discrete:
            actions = actions.long()
            log_p = torch.log_softmax(logits, dim=1)
            probs = log_p.exp()
            log_prob = log_p.gather(1, actions).squeeze(1)
            entropy = -(probs * log_p).sum(dim=1)
        else:
            log_prob = -F.binary_cross_entropy_with_logits(logits, actions, reduction="none").sum(dim=1)
            probs = torch.sigmoid(logits)
            entropy = F.binary_cross_entropy_with_logits(logits, probs, reduction="none").sum(dim=1)

        if ppo.normalize_advantage and size > 1:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        ratio = torch.exp(log_prob - old_log_prob)
        surrogate = advantages * ratio
        clipped_surrogate = advantages * torch.clamp(ratio, 1 - clip_range, 1 + clip_range)
        policy_loss = -torch.min(surrogate, clipped_surrogate).mean()
        clip_fraction = torch.mean((torch.abs(ratio - 1) > clip_range).float())
        if clip_range_vf is None:
            values_pred, value_in_range = values, None
        else:
            value_delta = values - old_values
            values_pred = old_values + torch.clamp(value_delta, -clip_range_vf, clip_range_vf)
            value_in_range = value_delta.abs() <= clip_range_vf
        value_loss = F.mse_loss(returns, values_pred)
        entropy_loss = -torch.mean(entropy)
        log_ratio = log_prob - old_log_prob
        approx_kl = torch.mean((ratio - 1) - log_ratio)  # ratio is exp(log_ratio), as SB3 takes it
        stats = [policy_loss, clip_fraction, value_loss, entropy_loss, approx_kl]
        if ppo.target_kl is not None and approx_kl.item() > 1.5 * ppo.target_kl:
            return stats, approx_kl

        # d(loss)/d(log_prob): the surrogate's branch that min() takes carries the gradient
        # (where both are equal, the ratio is inside the clip range and both carry half).
        grad_log_prob = torch.where(surrogate <= clipped_surrogate, advantages * ratio, 0.0).mul_(-1.0 / size)
        if self.discrete:  # d log_prob / d logits = onehot(action) - probs
            grad_logits = probs * grad_log_prob.neg().unsqueeze(1)
            grad_logits.scatter_add_(1, actions, grad_log_prob.unsqueeze(1))
            if ppo.ent_coef:  # d entropy / d logits = -probs * (log_p + entropy)
                grad_logits += (probs * (log_p + entropy.unsqueeze(1))).mul_(ppo.ent_coef / size)
        else:  # d log_prob / d logits = actions - probs, per button
            grad_logits = (actions - probs).mul_(grad_log_prob.unsqueeze(1))
            if ppo.ent_coef:  # d entropy / d logits = -logits * probs * (1 - probs)
                grad_logits += (logits * probs * (1 - probs)).mul_(ppo.ent_coef / size)
        grad_values = (values_pred - returns).mul_(ppo.vf_coef * 2.0 / size)
        if value_in_range is not None:
            grad_values.mul_(value_in_range)

        grads = self.grad_views
        self.actor.backward(grad_logits, actor_inputs, grads)
        self.critic.backward(grad_values.unsqueeze(1), critic_inputs, grads)
        # clip_grad_norm_: scale by max_norm / (norm + 1e-6) when that is below 1
        norm = torch.linalg.vector_norm(self.flat_grad)
        self.flat_grad.mul_(torch.clamp(ppo.max_grad_norm / (norm + 1e-6), max=1.0))
        self._optimizer_step()
        return stats, None

    def _optimizer_step(self) -> None:
        """``optimizer.step()``; for a fused Adam, after the first, its two kernels called directly.

        ``Adam.step`` (fused, one parameter group, no grad scaling) adds 1 to every step
        counter and calls ``torch._fused_adam_`` on the parameters, their gradients and
        state; around that it spends about 0.2 ms of Python per call, as much as the
        gradient of a minibatch of 64. The same two calls on the same tensors give the
        same parameters and state bit for bit (tests/test_agents_fast_ppo.py).
        """
        optimizer = self.ppo.policy.optimizer
        if self._adam is None:  # the first step of this update: Adam's own, which creates its state
            optimizer.step()
            group = optimizer.param_groups[0]
            direct = (group["fused"] and len(optimizer.param_groups) == 1 and not group["maximize"]
                      and not group["decoupled_weight_decay"] and getattr(optimizer, "grad_scale", None) is None)
            states = [optimizer.state[p] for p in group["params"]]
            self._adam = _AdamState(direct, group, [p.grad for p in group["params"]], [s["exp_avg"] for s in states],
                                    [s["exp_avg_sq"] for s in states], [s["step"] for s in states])
        elif not self._adam.direct:
            optimizer.step()
        else:
            a, group = self._adam, self._adam.group
            beta1, beta2 = group["betas"]
            torch._foreach_add_(a.steps, 1)
            torch._fused_adam_(group["params"], a.grads, a.exp_avgs, a.exp_avg_sqs, [], a.steps, amsgrad=False,
                               lr=group["lr"], beta1=beta1, beta2=beta2, weight_decay=group["weight_decay"],
                               eps=group["eps"], maximize=False, grad_scale=None, found_inf=None)


@dataclass
class _AdamState:
    """What ``Adam.step`` gathers before its kernel, gathered once per update."""

    direct: bool  # whether the kernel may be called directly (fused Adam, one plain group)
    group: dict[str, Any]
    grads: list[torch.Tensor]
    exp_avgs: list[torch.Tensor]
    exp_avg_sqs: list[torch.Tensor]
    steps: list[torch.Tensor]
