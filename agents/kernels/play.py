"""A job's play as compiled loops: a whole rollout, or a whole evaluation, in one call.

One game per rollout step (the thesis's recipe) makes each step a handful of tiny forward
passes, and a Python loop around them costs ten times their arithmetic. Here the loop,
the forward passes (:mod:`~slimebot.agents.kernels.mlp`), the sampling, the opponent, the
game's step (``envs/core.py``'s compiled ``_step_games``, on the core's own buffers) and
the rollout buffer's writes all run in compiled code; Python sees one call per rollout
or evaluation. Numeric rules: :mod:`slimebot.agents.kernels`.

Shapes: N games, P seats, L learners (seats 0..L-1), D observation numbers, A the head's
width (18 discrete actions, or 5 buttons), T rollout steps. A network is a row of a 2-D
float32 array in :mod:`~slimebot.agents.kernels.mlp`'s layout with its ``dims``; the
learners' actors ``actors`` [L, ...], critics ``critics`` [L, ...], the opponent's
``champions`` [P - L, ...] (seat L + k plays row k), and ``act`` their activation.

Sampling draws from counter-based streams (one ``rng`` [2] uint64: the key and the next
draw's number; the game's own generator, :func:`slimebot.envs.core.uniform`): a stream's
state is two integers, checkpointed with the job, and a draw depends on nothing else.

- Discrete: log-softmax in float64 (the logits' max subtracted, the sum of e^(l - max) in
  action order), rounded to float32; the action is the first whose float32 cumulative
  probability exceeds one uniform, as :func:`slimebot.agents.fast_policy.categorical_sample`.
- MultiBinary: button k pressed when a uniform falls below sigmoid(l_k); the log-probability
  sum_k (a_k l_k - softplus(l_k)) in float64, rounded to float32.
- A random opponent (before the first champion) presses each button when a uniform falls
  below 1/2, the reference's random policy.
"""

from __future__ import annotations

import numpy as np

from slimebot.agents.kernels.mlp import forward
from slimebot.agents.kernels.numerics import exp_block, exp_neg_block, log, sigmoid, softplus
from slimebot.envs.core import _float_state, _int_state, _step_games, uniform
from slimebot.envs.jit import compiled


@compiled
def _draw(rng):
    u = uniform(rng[0], rng[1])
    rng[1] += np.uint64(1)
    return u


@compiled
def log_softmax_rows(logits, rows, log_p, probs, scratch):
    """The discrete heads' numbers the draws need, for the first ``rows`` rows of ``logits``
    [>= rows, A]: ``log_p`` the log-softmax (float32: the log-probabilities SB3's buffer
    keeps) and ``probs`` each action's probability e^log_p (float32). ``scratch`` is float64
    [3, >= rows * A].

    Per row: the logits' max, e^(l - max) for each action, their sum in action order, the
    log of the sum; then each log-probability and each probability. The e^ of every row
    and action run as one block (:func:`~slimebot.agents.kernels.numerics.exp_neg_block`),
    whose elements the CPU overlaps and vectorizes; each element gets the same operations
    as alone, and every sum keeps its order, so a row's numbers are its bits alone."""
    a = logits.shape[1]
    count = rows * a
    terms, z, x = scratch[0], scratch[1], scratch[2]
    for i in range(rows):
        top = np.float64(logits[i, 0])
        for j in range(1, a):
            top = max(top, np.float64(logits[i, j]))
        for j in range(a):
            x[i * a + j] = top - np.float64(logits[i, j])
        terms[i] = top  # terms is free until the probabilities' block
    exp_neg_block(x, x, z, count)
    for i in range(rows):
        total = 0.0
        for j in range(a):
            total += x[i * a + j]
        lse = terms[i] + log(total)
        for j in range(a):
            log_p[i, j] = np.float32(np.float64(logits[i, j]) - lse)
            x[i * a + j] = np.float64(log_p[i, j])
    exp_block(x, terms, z, count)
    for i in range(rows):
        for j in range(a):
            probs[i, j] = np.float32(terms[i * a + j])


@compiled
def sampling_scratch(rows, a):
    """The sampling's buffers for up to ``rows`` rows of a head of width ``a``: ``log_p`` and
    ``probs`` [rows, a] (float32, :func:`log_softmax_rows`), its float64 scratch [3, rows * a]
    and one action [a]."""
    return (np.empty((rows, a), dtype=np.float32), np.empty((rows, a), dtype=np.float32),
            np.empty((3, rows * a)), np.empty(a, dtype=np.float32))


@compiled
def draw_row(logits, log_p, probs, discrete, rng, action):
    """Sample one game's action into ``action`` [A or 1] (float32, as SB3's buffer keeps
    actions) and return its log-probability (float32). Discrete: from the row's ``log_p``
    and ``probs`` (:func:`log_softmax_rows`), the first action whose float32 cumulative
    probability exceeds one uniform. Buttons: from the head's output ``logits`` [A]."""
    a = logits.shape[0]
    if discrete:
        u = _draw(rng)
        chosen = a - 1  # the last cumulative sum may round below 1: a draw above it takes the last
        cdf = np.float32(0.0)
        for j in range(a):
            cdf += probs[j]
            if np.float64(cdf) > u:
                chosen = j
                break
        action[0] = np.float32(chosen)
        return log_p[chosen]
    total = 0.0
    for k in range(a):
        x = np.float64(logits[k])
        pressed = _draw(rng) < sigmoid(x)
        action[k] = np.float32(1.0) if pressed else np.float32(0.0)
        total += (x if pressed else 0.0) - softplus(x)
    return np.float32(total)


@compiled
def write_seat_buttons(action, discrete, table, buttons_row):
    """One seat's five buttons from its action (a discrete index into ``table`` [A, 5], or buttons)."""
    if discrete:
        index = int(action[0])
        for k in range(5):
            buttons_row[k] = table[index, k]
    else:
        for k in range(5):
            buttons_row[k] = np.int8(action[k])


@compiled
def _playing(finished, active):
    """The games still playing, in game order, into ``active``; returns how many."""
    m = 0
    for g in range(finished.shape[0]):
        if not finished[g]:
            active[m] = g
            m += 1
    return m


@compiled
def _play_seat(obs, seat, net, dims, act, discrete, rng, table, buttons, finished, active, m, x, hidden, logits,
               log_p, probs, scratch, action):
    """One seat's buttons from ``net`` sampled, in the games still playing (``active[:m]``).

    The forward pass runs on those games' rows alone (a row's outputs depend on its own
    inputs only, so they are the bits it has among all the games); a finished game's draws
    are passed over, its stream's counter moved as its sample would have moved it, so
    every playing game draws the numbers it draws when every game is played. A finished
    game presses nothing: its frames no longer count."""
    for r in range(m):
        x[r, :] = obs[active[r], seat]
    forward(x[:m], net, dims, act, hidden, logits)
    if discrete:
        log_softmax_rows(logits, m, log_p, probs, scratch)
    passed_over = np.uint64(1) if discrete else np.uint64(dims[dims.shape[0] - 1])  # draws per sample
    r = 0
    for g in range(obs.shape[0]):
        if finished[g]:
            rng[1] += passed_over
            for b in range(5):
                buttons[g, seat, b] = np.int8(0)
            continue
        draw_row(logits[r], log_p[r], probs[r], discrete, rng, action)
        write_seat_buttons(action, discrete, table, buttons[g, seat])
        r += 1


@compiled
def _play_opponent(obs, n_learners, champions, dims, act, discrete, random_opponent, rng, table, buttons, finished,
                   active, m, x, hidden, logits, log_p, probs, scratch, action):
    """The opposing seats' buttons in the games still playing (see :func:`_play_seat`):
    random, or each seat's champion network sampled."""
    n, p = obs.shape[0], obs.shape[1]
    for k in range(p - n_learners):
        seat = n_learners + k
        if not random_opponent:
            _play_seat(obs, seat, champions[k], dims, act, discrete, rng, table, buttons, finished, active, m, x,
                       hidden, logits, log_p, probs, scratch, action)
            continue
        for g in range(n):
            for b in range(5):
                pressed = _draw(rng) < 0.5  # drawn for a finished game too: the stream's order stays
                buttons[g, seat, b] = np.int8(1) if pressed and not finished[g] else np.int8(0)


@compiled
def rollout(n_steps, depth, obs, episode_starts, floats, ints, words, touching, end_obs, constant_floats,
            constant_ints, actors, actor_dims, critics, critic_dims, act, discrete, champions, random_opponent,
            rngs, opponent_rng, table, gamma, gae_lambda, max_steps,
            buf_obs, buf_actions, buf_rewards, buf_starts, buf_values, buf_log_probs, buf_advantages, buf_returns,
            ep_step, ep_game, ep_length, ep_reward, ep_contacts, ep_region):
    """``n_steps`` steps of every game for every learner; returns how many episodes ended.

    In and out: obs [N, P, D] (float32, the current observations), episode_starts [N]
    (float32), the core's buffers, the streams ``rngs`` [L, 2] (learner l draws from row l)
    and ``opponent_rng``. Out, per learner l: buf_obs [L, T, N, D], buf_actions [L, T, N, A or 1],
    buf_rewards, buf_values, buf_log_probs, buf_advantages, buf_returns [L, T, N], and
    buf_starts [T, N], as SB3's RolloutBuffer holds them (rewards with the time limit's
    bootstrap added: gamma times the final observation's value), the returns and GAE
    advantages computed as its ``compute_returns_and_advantage``. Each ended episode:
    its step (1-based within the rollout), game, length, and per seat its reward,
    contacts and region steps (ep_* rows, in the order they ended).
    """
    n, p, d = obs.shape[0], obs.shape[1], obs.shape[2]
    n_learners = actors.shape[0]
    a = actor_dims[actor_dims.shape[0] - 1]
    width = max(np.max(actor_dims[1:]), np.max(critic_dims[1:]))
    x = np.empty((n, d), dtype=np.float32)
    hidden = np.empty((max(actor_dims.shape[0], critic_dims.shape[0]), n, width), dtype=np.float32)
    logits = np.empty((n, a), dtype=np.float32)
    values = np.empty((n, 1), dtype=np.float32)
    log_p, probs, scratch, action = sampling_scratch(n, a)
    buttons = np.empty((n, p, 5), dtype=np.int8)
    next_obs = np.empty_like(obs)
    reward = np.empty((n, p), dtype=np.float32)
    done = np.empty(n, dtype=np.bool_)
    one_obs = np.empty((1, d), dtype=np.float32)
    one_value = np.empty((1, 1), dtype=np.float32)
    no_game_over = np.zeros(n, dtype=np.bool_)  # a rollout plays every game at every step
    every_game = np.arange(n)
    (_, _, _, _, _, _, _, end_counts), _ = _float_state(floats, n, p)
    (_, _, _, _, _, _, end_t, _), _ = _int_state(ints, n, p)
    ended = 0
    for t in range(n_steps):
        for l in range(n_learners):
            for g in range(n):
                x[g, :] = obs[g, l]
            forward(x, actors[l], actor_dims, act, hidden, logits)
            forward(x, critics[l], critic_dims, act, hidden, values)
            if discrete:
                log_softmax_rows(logits, n, log_p, probs, scratch)
            for g in range(n):
                buf_obs[l, t, g, :] = x[g]
                buf_log_probs[l, t, g] = draw_row(logits[g], log_p[g], probs[g], discrete, rngs[l], buf_actions[l, t, g])
                buf_values[l, t, g] = values[g, 0]
                write_seat_buttons(buf_actions[l, t, g], discrete, table, buttons[g, l])
        _play_opponent(obs, n_learners, champions, actor_dims, act, discrete, random_opponent, opponent_rng, table,
                       buttons, no_game_over, every_game, n, x, hidden, logits, log_p, probs, scratch, action)
        _step_games(buttons, depth, next_obs, reward, done, floats, ints, words, touching, end_obs, constant_floats,
                    constant_ints)
        for g in range(n):
            if not done[g]:
                continue
            if end_t[g] >= max_steps:  # cut by the time limit: the final observation's value is the rest
                for l in range(n_learners):
                    one_obs[0, :] = end_obs[g, l]
                    forward(one_obs, critics[l], critic_dims, act, hidden, one_value)
                    reward[g, l] += np.float32(gamma) * one_value[0, 0]
            ep_step[ended], ep_game[ended], ep_length[ended] = t + 1, g, end_t[g]
            for s in range(p):
                ep_reward[ended, s] = end_counts[g, 0, s]
                ep_contacts[ended, s] = end_counts[g, 2, s]
                ep_region[ended, s] = end_counts[g, 3, s]
            ended += 1
        for g in range(n):
            buf_starts[t, g] = episode_starts[g]
            for l in range(n_learners):
                buf_rewards[l, t, g] = reward[g, l]
            episode_starts[g] = np.float32(1.0) if done[g] else np.float32(0.0)
        obs[:] = next_obs

    # the returns and advantages (RolloutBuffer.compute_returns_and_advantage, in float32)
    g32, lam32 = np.float32(gamma), np.float32(gae_lambda)
    for l in range(n_learners):
        for g in range(n):
            x[g, :] = obs[g, l]
        forward(x, critics[l], critic_dims, act, hidden, values)
        for g in range(n):
            last = np.float32(0.0)
            for t in range(n_steps - 1, -1, -1):
                if t == n_steps - 1:
                    non_terminal = np.float32(1.0) - episode_starts[g]
                    next_value = values[g, 0]
                else:
                    non_terminal = np.float32(1.0) - buf_starts[t + 1, g]
                    next_value = buf_values[l, t + 1, g]
                delta = buf_rewards[l, t, g] + g32 * next_value * non_terminal - buf_values[l, t, g]
                last = delta + g32 * lam32 * non_terminal * last
                buf_advantages[l, t, g] = last
                buf_returns[l, t, g] = last + buf_values[l, t, g]
    return ended


@compiled
def evaluate(depth, obs, floats, ints, words, touching, end_obs, constant_floats, constant_ints, actors, actor_dims,
             act, discrete, champions, random_opponent, rngs, opponent_rng, table, lengths, scores, contacts):
    """Play every game until its first episode ends (the learners' actors sampled, the opponent
    as in :func:`rollout`); write each game's first episode's length [N], the learners' score
    [N] (seat 0's: a team shares it) and each learner's contacts [N, L]. Games whose episode
    is over are stepped on with the others and no longer count; their policies are not run
    (:func:`_play_seat`: the playing games' bits are those of playing every game). Returns
    the steps played."""
    n, p, d = obs.shape[0], obs.shape[1], obs.shape[2]
    n_learners = actors.shape[0]
    a = actor_dims[actor_dims.shape[0] - 1]
    x = np.empty((n, d), dtype=np.float32)
    hidden = np.empty((actor_dims.shape[0], n, np.max(actor_dims[1:])), dtype=np.float32)
    logits = np.empty((n, a), dtype=np.float32)
    log_p, probs, scratch, action = sampling_scratch(n, a)
    buttons = np.empty((n, p, 5), dtype=np.int8)
    reward = np.empty((n, p), dtype=np.float32)
    done = np.empty(n, dtype=np.bool_)
    finished = np.zeros(n, dtype=np.bool_)
    active = np.empty(n, dtype=np.int64)
    (_, _, _, _, _, _, _, end_counts), _ = _float_state(floats, n, p)
    (_, _, _, _, _, _, end_t, _), _ = _int_state(ints, n, p)
    playing = n
    steps = 0
    while playing > 0:
        m = _playing(finished, active)  # late in training the longest episodes run alone
        for l in range(n_learners):
            _play_seat(obs, l, actors[l], actor_dims, act, discrete, rngs[l], table, buttons, finished, active, m, x,
                       hidden, logits, log_p, probs, scratch, action)
        _play_opponent(obs, n_learners, champions, actor_dims, act, discrete, random_opponent, opponent_rng, table,
                       buttons, finished, active, m, x, hidden, logits, log_p, probs, scratch, action)
        _step_games(buttons, depth, obs, reward, done, floats, ints, words, touching, end_obs, constant_floats,
                    constant_ints)
        steps += 1
        for g in range(n):
            if done[g] and not finished[g]:
                finished[g] = True
                playing -= 1
                lengths[g] = end_t[g]
                scores[g] = end_counts[g, 1, 0]
                for l in range(n_learners):
                    contacts[g, l] = end_counts[g, 2, l]
    return steps


@compiled
def act_deterministic(obs, actor, dims, act, discrete, actions):
    """The policy's most likely actions for observations [B, D] into ``actions`` [B, A or 1]
    (SB3's ``predict(deterministic=True)``: the arg-max, or each button whose logit is above 0)."""
    b = obs.shape[0]
    a = dims[dims.shape[0] - 1]
    hidden = np.empty((dims.shape[0], b, np.max(dims[1:])), dtype=np.float32)
    logits = np.empty((b, a), dtype=np.float32)
    forward(obs, actor, dims, act, hidden, logits)
    for i in range(b):
        if discrete:
            best = 0
            for j in range(1, a):
                if logits[i, j] > logits[i, best]:
                    best = j
            actions[i, 0] = np.float32(best)
        else:
            for j in range(a):
                actions[i, j] = np.float32(1.0) if logits[i, j] > np.float32(0.0) else np.float32(0.0)
