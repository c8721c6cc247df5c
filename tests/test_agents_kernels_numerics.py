"""The compiled learner's transcendental functions: accurate to float64 rounding, and the same bits everywhere."""

import hashlib
import math

import numpy as np
import pytest

from slimebot.agents.kernels import numerics

RNG = np.random.default_rng(20261221)
WIDE = np.concatenate([RNG.normal(0, 3, 4000), RNG.uniform(-40, 40, 1000),
                       10 ** RNG.uniform(-30, 0, 1000), -(10 ** RNG.uniform(-30, 0, 1000)), [0.0, -0.0]])
POSITIVE = np.concatenate([10 ** RNG.uniform(-37, 37, 3000), RNG.uniform(1, 20, 2000), [1.0]])


def _relative_error(values, reference):
    return np.max(np.abs(values - reference) / np.maximum(np.abs(reference), 1e-300))


@pytest.mark.parametrize("name, reference, inputs", [
    ("tanh", math.tanh, WIDE),
    ("sigmoid", lambda x: 1 / (1 + math.exp(-x)) if x >= 0 else math.exp(x) / (1 + math.exp(x)), WIDE),
    ("exp", math.exp, WIDE[WIDE <= 88]),
    ("exp_neg", lambda y: math.exp(-y), np.abs(WIDE[np.abs(WIDE) <= 128])),
    ("softplus", lambda x: max(x, 0.0) + math.log1p(math.exp(-abs(x))), WIDE),
    ("log", math.log, POSITIVE),
    ("log1p", math.log1p, 10 ** RNG.uniform(-30, 1, 3000)),
])
def test_each_function_is_within_float64_rounding_of_math_s(name, reference, inputs):
    fn = getattr(numerics, name)
    values = np.array([fn(float(x)) for x in inputs])
    expected = np.array([reference(float(x)) for x in inputs])
    assert _relative_error(values, expected) < 1e-13
    # rounded to float32, as the learner keeps them: the correctly rounded value nearly always
    assert np.mean(values.astype(np.float32) != expected.astype(np.float32)) < 1e-3


def test_saturation_and_signs():
    assert numerics.tanh(30.0) == 1.0 and numerics.tanh(-30.0) == -1.0
    assert math.copysign(1.0, numerics.tanh(-0.0)) in (1.0, -1.0) and numerics.tanh(0.0) == 0.0
    assert numerics.sigmoid(0.0) == 0.5
    assert numerics.exp_neg(1e9) == numerics.exp_neg(128.0) > 0.0
    assert np.float32(numerics.exp_neg(128.0)) == 0.0  # below float32: clamping moves nothing stored


def test_the_same_bits_as_committed():
    """A digest of the functions' float64 outputs on a fixed grid: any CPU gives these bits
    (only + - * / in a fixed order, no fast-math, no library call), so a change here is a
    change of the functions, which changes every compiled job's bits."""
    grid = np.linspace(-20.0, 20.0, 4001)
    out = [numerics.tanh(x) for x in grid] + [numerics.sigmoid(x) for x in grid]
    out += [numerics.exp(x) for x in grid] + [numerics.log(x) for x in np.linspace(1e-3, 50.0, 4001)]
    out += [numerics.log1p(x) for x in np.linspace(0.0, 1.0, 1001)]
    digest = hashlib.sha256(np.asarray(out, dtype=np.float64).tobytes()).hexdigest()[:16]
    assert digest == GOLDEN_DIGEST


GOLDEN_DIGEST = "50616adc26e55f83"


@pytest.mark.parametrize("rows, n", [(1, 64), (7, 64), (3, 5), (2, 1)])
def test_tanh_rows_gives_tanh_s_bits_in_place(rows, n):
    """The forward passes' tanh (over a block, in passes) computes each element as the scalar
    tanh does, rounded to float32; the columns past n are not touched."""
    block = np.concatenate([WIDE, np.full(rows * (n + 3), 0.5)])[:rows * (n + 3)].astype(np.float32)
    block = block.reshape(rows, n + 3)
    expected = block.copy()
    expected[:, :n] = np.array([[np.float32(numerics.tanh(float(v))) for v in row[:n]] for row in block])
    numerics.tanh_rows(block, rows, n)
    assert np.array_equal(block.view(np.int32), expected.view(np.int32))


@pytest.mark.parametrize("count", [1, 5, 18, len(WIDE)])
def test_the_blocks_give_exp_neg_s_and_exp_s_bits(count):
    """exp_neg_block and exp_block (the softmax's e^, in passes) compute each element as the
    scalar function does; past ``count`` nothing is written."""
    y = np.abs(WIDE[:count]).copy()
    y[::7] = np.minimum(y[::7] * 40.0, 1e9)  # some above the clamp at 128
    out, z = np.full(count + 2, 7.0), np.empty(count)
    numerics.exp_neg_block(y, out, z, count)
    expected = np.array([numerics.exp_neg(float(v)) for v in y])
    assert np.array_equal(out[:count].view(np.int64), expected.view(np.int64)) and np.all(out[count:] == 7.0)
    x = WIDE[:count][WIDE[:count] <= 88].copy()
    out = np.empty(len(x))
    numerics.exp_block(x, out, np.empty(len(x)), len(x))
    assert np.array_equal(out.view(np.int64), np.array([numerics.exp(float(v)) for v in x]).view(np.int64))
    numerics.exp_neg_block(y, y, z, count)  # in place
    assert np.array_equal(y.view(np.int64), expected.view(np.int64))
