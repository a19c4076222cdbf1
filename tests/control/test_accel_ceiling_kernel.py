"""The platoon-aware acceleration ceiling as a kernel against the NumPy code it replaced."""

import numpy as np
from numba import njit

from platoon_env.control.supervision import grade_force_n, platoon_accel_ceiling_kernel, sustainable_accel_mps2


def _ceiling_oracle(traction, resistance, mass, m_eq, g, grade, reserve, vehicles=None):
    each = (
        np.reshape(reserve, (-1, 1)) * traction
        - resistance
        - mass * g * np.reshape(grade, (-1, 1)) / np.sqrt(1.0 + np.reshape(grade, (-1, 1)) ** 2)
    ) / m_eq
    if vehicles is not None:
        each = np.where(vehicles, each, np.inf)
    return each.min(axis=1)


def _inputs(b, v, seed=0):
    rng = np.random.default_rng(seed)
    return (
        rng.uniform(2e3, 8e3, (b, v)),
        rng.uniform(100.0, 600.0, (b, v)),
        rng.uniform(1.8e3, 2.6e3, (b, v)),
        rng.uniform(1.9e3, 2.7e3, (b, v)),
        9.81,
        rng.uniform(-0.06, 0.08, b),
        rng.uniform(0.6, 1.0, b),
    )


def test_ceiling_kernel_equals_the_numpy_minimum_over_members():
    b, v = 64, 6
    args = _inputs(b, v)
    members = np.random.default_rng(1).random((b, v)) > 0.3
    members[0] = False  # no member: no ceiling
    out = np.full(b, -5.0)
    active = np.ones(b, dtype=bool)
    active[-1] = False
    platoon_accel_ceiling_kernel(*args, members, active, out)
    want = _ceiling_oracle(*args, members)
    np.testing.assert_allclose(out[:-1], want[:-1], rtol=1e-13)
    assert out[0] == np.inf and out[-1] == -5.0  # untouched while inactive
    # every vehicle a member: the plain minimum; a NaN speed-dependent input stays in its platoon
    args[0][3, 2] = np.nan
    platoon_accel_ceiling_kernel(*args, np.ones((b, v), dtype=bool), np.ones(b, dtype=bool), out)
    want = _ceiling_oracle(*args)
    assert np.isnan(out[3]) and np.isfinite(np.delete(out, 3)).all()
    np.testing.assert_allclose(np.delete(out, 3), np.delete(want, 3), rtol=1e-13)


@njit(cache=False)
def _ceiling_inside(traction, resistance, mass, m_eq, g, grade, reserve, members, active, out):
    platoon_accel_ceiling_kernel(traction, resistance, mass, m_eq, g, grade, reserve, members, active, out)
    return out.min()


def test_ceiling_kernel_composes_inside_another_compiled_function():
    args = _inputs(3, 4, seed=4)
    out = np.empty(3)
    lowest = _ceiling_inside(*args, np.ones((3, 4), dtype=bool), np.ones(3, dtype=bool), out)
    k = int(np.argmin(out))
    each = sustainable_accel_mps2(
        args[0][k], args[1][k], grade_force_n(args[2][k], 9.81, args[5][k]), args[3][k], args[6][k]
    )
    assert lowest == out[k] == each.min()
