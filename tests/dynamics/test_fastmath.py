"""The kernels' polynomial elementary functions against libm, and their NumPy twins.

The bounds are the fits' measured maxima rounded up (atan 3.5e-9, sin 3.4e-9, exp 2.1e-8): a
wrong coefficient, a range reduction off by a branch or a lost sign breaks them by orders of
magnitude. The twins must agree with the compiled functions to rounding, because the reference
kernel uses them.
"""

import math

import numpy as np

from platoon_env.dynamics.fastmath import (
    atan_ratio_nonnegative,
    fast_atan_np,
    fast_exp_small,
    fast_exp_small_np,
    fast_sin_np,
    sin_nonnegative,
    small_angle_sin_cos,
)


def test_atan_all_reals():
    """The twin (any sign) against libm; the compiled kernel form on the magnitudes."""
    x = np.concatenate([np.linspace(-50, 50, 20001), np.geomspace(1e-9, 1e9, 2001), -np.geomspace(1e-9, 1e9, 2001)])
    got = fast_atan_np(x)
    assert np.abs(got - np.arctan(x)).max() < 4e-9
    compiled = np.array([atan_ratio_nonnegative(abs(v), 1.0) for v in x])
    np.testing.assert_allclose(compiled, np.abs(got), rtol=0, atol=1e-15)
    # odd, and exact at 0 and at the infinities
    np.testing.assert_array_equal(fast_atan_np(-x), -got)
    assert fast_atan_np(0.0) == 0.0 and fast_atan_np(math.inf) == 0.5 * math.pi
    assert atan_ratio_nonnegative(0.0, 1.0) == 0.0 and atan_ratio_nonnegative(math.inf, 1.0) == 0.5 * math.pi


def test_sin_on_its_domain():
    x = np.linspace(-1.5 * math.pi, 1.5 * math.pi, 20001)
    got = fast_sin_np(x)
    assert np.abs(got - np.sin(x)).max() < 4e-9
    np.testing.assert_array_equal(fast_sin_np(-x), -got)


def test_sin_nonnegative_on_its_domain():
    x = np.linspace(0.0, 1.5 * math.pi, 20001)
    got = np.array([sin_nonnegative(v) for v in x])
    assert np.abs(got - np.sin(x)).max() < 4e-9
    np.testing.assert_allclose(got, fast_sin_np(x), rtol=0, atol=1e-15)


def test_fast_exp_small_on_its_domain():
    x = np.linspace(-2.5, 2.5, 5001)
    got = np.array([fast_exp_small(v) for v in x])
    assert np.abs(got / np.exp(x) - 1.0).max() < 2.5e-8
    assert fast_exp_small(0.0) == 1.0
    np.testing.assert_allclose(fast_exp_small_np(x), got, rtol=1e-14)


def test_small_angle_sin_cos():
    x = np.linspace(-0.35, 0.35, 2001)
    s = np.array([small_angle_sin_cos(v) for v in x])
    assert np.abs(s[:, 0] - np.sin(x)).max() < 3e-13
    assert np.abs(s[:, 1] - np.cos(x)).max() < 3e-13


def test_atan_ratio_every_range():
    rng = np.random.default_rng(0)
    y = np.abs(rng.standard_normal(4000) * np.exp(rng.uniform(-8, 8, 4000)))
    d = np.abs(rng.standard_normal(4000) * np.exp(rng.uniform(-8, 8, 4000)))
    got = np.array([atan_ratio_nonnegative(a, b) for a, b in zip(y, d, strict=True)])
    np.testing.assert_allclose(got, np.arctan(y / d), rtol=0, atol=4e-9)
    # the range boundaries and infinity
    for t in (math.tan(math.pi / 8), math.tan(3 * math.pi / 8), 1.0, math.inf):
        assert abs(atan_ratio_nonnegative(t, 1.0) - math.atan(t)) < 4e-9
        assert abs(fast_atan_np(-t) + math.atan(t)) < 4e-9
    assert atan_ratio_nonnegative(math.inf, 2.0) == 0.5 * math.pi
