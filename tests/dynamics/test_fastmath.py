"""The kernels' polynomial elementary functions against libm, and their NumPy twins."""
import math

import numpy as np

from platoon_env.dynamics.fastmath import (fast_atan, fast_atan_np, fast_exp_small, fast_exp_small_np, fast_sin,
                                           fast_sin_np, small_angle_sin_cos)


def test_fast_atan_all_reals():
    x = np.concatenate([np.linspace(-50, 50, 20001), np.geomspace(1e-9, 1e9, 2001), -np.geomspace(1e-9, 1e9, 2001)])
    err = np.array([abs(fast_atan(v) - math.atan(v)) for v in x])
    assert err.max() < 3e-13
    np.testing.assert_allclose(fast_atan_np(x), [fast_atan(v) for v in x], rtol=0, atol=1e-15)


def test_fast_sin_on_its_domain():
    x = np.linspace(-1.5 * math.pi, 1.5 * math.pi, 20001)
    assert max(abs(fast_sin(v) - math.sin(v)) for v in x) < 1e-15
    np.testing.assert_allclose(fast_sin_np(x), np.sin(x), rtol=0, atol=1e-15)


def test_fast_exp_small_on_its_domain():
    x = np.linspace(-2.5, 2.5, 5001)
    assert max(abs(fast_exp_small(v) / math.exp(v) - 1.0) for v in x) < 1e-13
    np.testing.assert_allclose(fast_exp_small_np(x), np.exp(x), rtol=1e-13)


def test_small_angle_sin_cos():
    x = np.linspace(-0.35, 0.35, 2001)
    s = np.array([small_angle_sin_cos(v) for v in x])
    assert np.abs(s[:, 0] - np.sin(x)).max() < 3e-13
    assert np.abs(s[:, 1] - np.cos(x)).max() < 3e-13


def test_fast_atan_ratio_every_sign_and_range():
    from platoon_env.dynamics.fastmath import fast_atan_ratio

    rng = np.random.default_rng(0)
    y = rng.standard_normal(4000) * np.exp(rng.uniform(-8, 8, 4000))
    d = rng.standard_normal(4000) * np.exp(rng.uniform(-8, 8, 4000))
    got = np.array([fast_atan_ratio(a, b) for a, b in zip(y, d)])
    np.testing.assert_allclose(got, np.arctan(y / d), rtol=0, atol=3e-13)
    # the range boundaries and infinities
    for t in (math.tan(math.pi / 8), math.tan(3 * math.pi / 8), 1.0, math.inf, -math.inf):
        assert abs(fast_atan(t) - math.atan(t)) < 3e-13
