"""The transcendental functions of the compiled learner, written out so that every CPU gives their bits.

torch's ``tanh``, ``exp`` and ``log`` come from MKL, SLEEF or the C library, chosen by the
CPU's instruction set and the library's version, and their last bits differ between them.
These are built from ``+ - * /`` and ``sqrt`` only (each an IEEE-754 operation, correctly
rounded on every CPU), evaluated in float64 in the written order (:mod:`slimebot.envs.jit`'s
rules: no fast-math, so no reassociation and no FMA contraction), with no table and no
branch in the hot ones, so that a loop over them vectorizes without changing a bit.

Accuracy: each is within about 5e-14 relative of the true value (float64), so rounded to
float32, as the learner stores everything, it is the correctly rounded float32 except in
about one case in a million, where it is one unit in the last place off: as close to
torch's float32 results as torch's own libraries are to each other
(``tests/test_agents_kernels_numerics.py`` measures it against ``math``).

- :func:`exp_neg` is the core: e^-y for 0 <= y <= 128 as (e^-(y/256))^256, the inner
  value a degree-14 Taylor polynomial (|y/256| <= 1/2, remainder below 1e-16 relative),
  then eight squarings (each doubles the relative error: at most 5.2e-14 in all, measured
  over [0, 128]). y is clamped at 128: e^-128 is below float32's smallest number, so
  nothing stored as float32 moves.
  :func:`exp_neg_block` and :func:`exp_block` run the same operations over a block of
  numbers in passes (the softmax of the sampler and of the update), the same bits.
- :func:`expm1_neg` is e^-y - 1 the same way, doubling the argument as e^2z - 1 = m (m + 2),
  so that :func:`tanh` = -m / (2 + m) does not cancel near 0 (:func:`tanh_rows`: the same
  operations over a block of float32, in passes that the CPU overlaps); :func:`sigmoid` takes e^-|x|
  from :func:`exp_neg` and :func:`exp` takes 1/e^-x for x > 0. Neither branches (the
  clamps and the sign are selects), so a loop of them vectorizes.
- :func:`log` (x in (0, 2^126]): x scaled by powers of two (exact) into [sqrt(1/2), sqrt(2)),
  then log(m) = 2 atanh((m - 1)/(m + 1)) as an odd series; :func:`log1p` as Kahan's
  log(1 + t) * t / ((1 + t) - 1), exact to rounding for small t.
"""

from __future__ import annotations

import numpy as np

from slimebot.envs.jit import compiled

_LN2 = 0.6931471805599453
_SQRT2 = 1.4142135623730951
# 1/k! for k = 0..15: the Taylor coefficients of e^z, Horner from the highest.
_INV_FACTORIAL = tuple(1.0 / float(np.prod(np.arange(1, k + 1, dtype=np.float64))) for k in range(16))
(_F0, _F1, _F2, _F3, _F4, _F5, _F6, _F7, _F8, _F9, _F10, _F11, _F12, _F13, _F14, _F15) = _INV_FACTORIAL
_EXP_NEG_MAX = 128.0


@compiled
def _reduced_argument(y):
    """z = -y/256 with y clamped at 128 (the division exact: a power of two): e^-y = (e^z)^256."""
    return min(y, _EXP_NEG_MAX) * (-1.0 / 256.0)


@compiled
def _exp_series_head(z):
    """The first five Horner steps of e^z's Taylor series (1/14! down to 1/9!)."""
    return ((((_F14 * z + _F13) * z + _F12) * z + _F11) * z + _F10) * z + _F9


@compiled
def _exp_series_tail(p, z):
    """Horner steps 1/8! down to 1/0!."""
    return ((((((((p * z + _F8) * z + _F7) * z + _F6) * z + _F5) * z + _F4) * z + _F3) * z + _F2) * z + _F1) * z + _F0


@compiled
def _square_four_times(p):
    """p^16."""
    p = p * p
    p = p * p
    p = p * p
    return p * p


@compiled
def exp_neg(y):
    """e^-y for y >= 0 (float64); y above 128 gives e^-128 (below any float32)."""
    z = _reduced_argument(y)
    return _square_four_times(_square_four_times(_exp_series_tail(_exp_series_head(z), z)))  # (e^z)^256


@compiled
def exp_neg_block(y, out, z, count):
    """out[:count] = exp_neg(y[:count]) (float64; ``out`` may be ``y``; ``z`` [>= count] is
    scratch): each element exactly as :func:`exp_neg` computes it, in passes as
    :func:`tanh_rows` runs tanh's, so the same bits."""
    for j in range(count):
        z[j] = _reduced_argument(y[j])
        out[j] = _exp_series_head(z[j])
    for j in range(count):
        out[j] = _exp_series_tail(out[j], z[j])
    for j in range(count):
        out[j] = _square_four_times(out[j])
    for j in range(count):
        out[j] = _square_four_times(out[j])


@compiled
def exp(x):
    """e^x (float64) for x <= 128; x < -128 gives e^-128."""
    if x > 0.0:
        return 1.0 / exp_neg(x)
    return exp_neg(-x)


@compiled
def exp_block(x, out, z, count):
    """out[:count] = exp(x[:count]) (float64; ``z`` [>= count] is scratch, ``out`` not ``x``):
    each element as :func:`exp` computes it (its branch a select), so the same bits."""
    for j in range(count):
        out[j] = x[j] if x[j] > 0.0 else -x[j]
    exp_neg_block(out, out, z, count)
    for j in range(count):
        out[j] = 1.0 / out[j] if x[j] > 0.0 else out[j]


@compiled
def _expm1_series_head(z):
    """The first two Horner steps of e^z - 1's Taylor series (1/15! down to 1/13!)."""
    return (_F15 * z + _F14) * z + _F13


@compiled
def _expm1_series_middle(p, z):
    """Horner steps 1/12! down to 1/7!."""
    return (((((p * z + _F12) * z + _F11) * z + _F10) * z + _F9) * z + _F8) * z + _F7


@compiled
def _expm1_series_tail(p, z):
    """Horner steps 1/6! down to 1/1!."""
    return (((((p * z + _F6) * z + _F5) * z + _F4) * z + _F3) * z + _F2) * z + _F1


@compiled
def _double_four_times(m):
    """e^z - 1 to e^16z - 1: four doublings of the argument, e^2z - 1 = m (m + 2)."""
    m = m * (m + 2.0)
    m = m * (m + 2.0)
    m = m * (m + 2.0)
    return m * (m + 2.0)


@compiled
def expm1_neg(y):
    """e^-y - 1 for y >= 0 (float64), clamped as :func:`exp_neg`: m = e^z - 1 for z = -y/256
    from its Taylor series (no cancellation near 0), then eight doublings of the argument,
    e^2z - 1 = m (m + 2), which keep the relative error near m's."""
    z = _reduced_argument(y)
    m = _expm1_series_tail(_expm1_series_middle(_expm1_series_head(z), z), z) * z
    return _double_four_times(_double_four_times(m))


@compiled
def _tanh_from_expm1(m, x):
    """tanh(x) from m = e^-2|x| - 1: -m / (2 + m), with x's sign (a select, not a branch)."""
    t = -m / (2.0 + m)
    return t if x >= 0.0 else -t


@compiled
def tanh(x):
    """tanh(x) (float64), its sign x's: -m / (2 + m) with m = e^-2|x| - 1 (:func:`expm1_neg`),
    which does not cancel near 0 as (1 - e) / (1 + e) would. No branch: it vectorizes."""
    return _tanh_from_expm1(expm1_neg(2.0 * abs(x)), x)


@compiled
def tanh_rows(y, rows, n):
    """y[:rows, :n] = tanh(y[:rows, :n]) in place (float32 in and out, float64 between): each
    element exactly as :func:`tanh` computes it, so the same bits.

    Why in passes: one element's tanh is a chain of about 47 dependent operations, and a
    loop that runs the whole chain per element leaves the CPU waiting on their latency (its
    out-of-order window holds only a few chains at once). Cut into five passes over a row,
    each pass a short chain per element, the window holds many elements' chains at once,
    and every pass vectorizes across the row. Same operations per element, in the same
    order: no bit moves (``tests/test_agents_kernels_numerics.py``)."""
    scratch = np.empty((2, n))
    z = scratch[0]
    p = scratch[1]
    for i in range(rows):
        row = y[i, :n]
        for j in range(n):
            z[j] = _reduced_argument(2.0 * abs(np.float64(row[j])))
            p[j] = _expm1_series_head(z[j])
        for j in range(n):
            p[j] = _expm1_series_middle(p[j], z[j])
        for j in range(n):
            p[j] = _expm1_series_tail(p[j], z[j]) * z[j]
        for j in range(n):
            p[j] = _double_four_times(p[j])
        for j in range(n):
            row[j] = np.float32(_tanh_from_expm1(_double_four_times(p[j]), np.float64(row[j])))


@compiled
def sigmoid(x):
    """1 / (1 + e^-x) (float64), from e^-|x| on both sides so that nothing overflows."""
    e = exp_neg(abs(x))
    return 1.0 / (1.0 + e) if x >= 0.0 else e / (1.0 + e)


@compiled
def log(x):
    """The natural logarithm (float64) of 0 < x <= 2^126 (a float32's range)."""
    k = 0.0
    m = x
    while m >= _SQRT2:
        m *= 0.5
        k += 1.0
    while m < _SQRT2 * 0.5:
        m *= 2.0
        k -= 1.0
    z = (m - 1.0) / (m + 1.0)  # |z| <= 0.1716
    z2 = z * z
    # 2 atanh(z) = 2 (z + z^3/3 + ... + z^23/23): the next term is below 2e-19 relative
    s = 1.0 / 23.0
    s = s * z2 + 1.0 / 21.0
    s = s * z2 + 1.0 / 19.0
    s = s * z2 + 1.0 / 17.0
    s = s * z2 + 1.0 / 15.0
    s = s * z2 + 1.0 / 13.0
    s = s * z2 + 1.0 / 11.0
    s = s * z2 + 1.0 / 9.0
    s = s * z2 + 1.0 / 7.0
    s = s * z2 + 1.0 / 5.0
    s = s * z2 + 1.0 / 3.0
    s = s * z2 + 1.0
    return k * _LN2 + 2.0 * z * s


@compiled
def log1p(t):
    """log(1 + t) (float64) for t >= 0, accurate for small t (Kahan's correction)."""
    u = 1.0 + t
    if u == 1.0:
        return t
    return log(u) * t / (u - 1.0)


@compiled
def softplus(x):
    """log(1 + e^x) (float64), as max(x, 0) + log1p(e^-|x|)."""
    return max(x, 0.0) + log1p(exp_neg(abs(x)))
