"""The compiled learner: a job's forward passes, sampling, rollouts, evaluations and PPO
updates as numba kernels, with numeric rules that give the same bits on every CPU.

The rules, for every kernel here (and the game's step, :mod:`slimebot.envs.jit`):

- no fast-math: each ``+ - * /`` is one IEEE-754 operation in the written order, with
  no reassociation and no FMA contraction, so no CPU's vector width or fused
  multiply-add can change a result;
- every sum runs in one fixed order, written as a loop; loops that vectorize do so
  across independent outputs (the columns of a layer), never across the terms of one sum;
- no BLAS, MKL or C-library transcendental: ``tanh``, ``exp``, ``log`` are
  :mod:`slimebot.agents.kernels.numerics`'s, built from ``+ - * /``;
- float32 storage and products as torch's, so results agree with torch's to float rounding.
"""
