"""Tests of the polymer draft-gear coupler force (sign: + = tension, +F on the rear car)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numba import njit

from platoon_env._validation import ParameterError
from platoon_env.dynamics.coupler import (
    DRAFT_GEAR_KERNEL_FIELDS,
    DraftGearParams,
    coupler_damping_bound,
    coupler_stiffness_bound,
    draft_gear_force,
    draft_gear_force_scalar,
    hysteresis_energy_per_cycle_j,
)

DEFAULT = DraftGearParams()


@njit
def _force_grid(xs, vs, a):
    """F at the pairs (xs[i], vs[i]) (compiled loop, so fine grids stay fast). The parameters
    are spelled out: numba refuses ``*args`` calls to ``inline="always"`` functions."""
    out = np.empty(xs.size)
    for i in range(xs.size):
        out[i] = draft_gear_force(xs[i], vs[i], a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8])
    return out


def grid(xs, vs, p=DEFAULT):
    xs = np.asarray(xs, dtype=float)
    vs = np.broadcast_to(np.asarray(vs, dtype=float), xs.shape).copy()
    return _force_grid(xs, vs, p.as_array())


def test_defaults_and_derived_loading_curve():
    p = DEFAULT
    assert (p.slack_m, p.travel_m, p.initial_stiffness_npm, p.force_at_travel_n) == (0.001, 0.060, 5e6, 0.8e6)
    assert (p.unloading_ratio, p.switch_velocity_mps, p.damping_nspm, p.lockup_stiffness_npm) == (0.6, 0.0075, 3e4, 8e7)
    assert p.effective_travel_m == pytest.approx(0.0595)
    k3 = (0.8e6 - 5e6 * 0.0595) / 0.0595**3
    assert p.hardening_npm3 == pytest.approx(k3, rel=1e-14)
    assert k3 == pytest.approx(2.3855e9, rel=1e-4)
    assert float(p.loading_force_n(0.0595)) == pytest.approx(0.8e6, rel=1e-14)
    assert len(p.kernel_args()) == len(DRAFT_GEAR_KERNEL_FIELDS)
    assert p.kernel_args()[3] == p.hardening_npm3
    np.testing.assert_array_equal(p.as_array(), p.kernel_args())


def test_force_levels_at_the_end_of_travel():
    p = replace(DEFAULT, damping_nspm=0.0)
    # loading (|x| growing, beyond the switch band), unloading, and the mean at v = 0
    assert draft_gear_force_scalar(0.060, 1.0, p) == pytest.approx(0.8e6, rel=1e-14)
    assert draft_gear_force_scalar(0.060, -1.0, p) == pytest.approx(0.6 * 0.8e6, rel=1e-14)
    assert draft_gear_force_scalar(0.060, 0.0, p) == pytest.approx(0.8 * 0.8e6, rel=1e-14)
    # buff mirrors draft: loading there means v < 0
    assert draft_gear_force_scalar(-0.060, -1.0, p) == pytest.approx(-0.8e6, rel=1e-14)
    # initial stiffness just beyond the slack, loading
    x = 0.0005 + 1e-6
    assert draft_gear_force_scalar(x, 1.0, p) == pytest.approx(5e6 * 1e-6, rel=1e-6)


def test_tension_sign_convention():
    """Extension (front car ahead of its nominal place) gives tension F > 0, which the kernel
    applies as +F on the rear car (pulled forward) and -F on the front car (held back)."""
    assert draft_gear_force_scalar(0.01, 0.0, DEFAULT) > 0.0
    assert draft_gear_force_scalar(-0.01, 0.0, DEFAULT) < 0.0
    # damping resists the relative motion: separating (v > 0) adds tension
    assert draft_gear_force_scalar(0.01, 0.05, DEFAULT) > draft_gear_force_scalar(0.01, -0.05, DEFAULT)


def test_zero_force_within_the_slack():
    xs = np.linspace(-0.0005, 0.0005, 1001)
    np.testing.assert_array_equal(grid(xs, 0.0), 0.0)
    for v in (-0.2, -0.005, 0.005, 0.2):  # the damper is not in contact either
        np.testing.assert_array_equal(grid(xs, v), 0.0)
    assert draft_gear_force_scalar(0.0, 0.3, replace(DEFAULT, slack_m=0.0)) == 0.0


def test_odd_symmetry():
    rng = np.random.default_rng(7)
    xs = rng.uniform(-0.09, 0.09, 4000)
    vs = rng.uniform(-0.05, 0.05, 4000)
    for p in (DEFAULT, replace(DEFAULT, slack_m=0.0), replace(DEFAULT, slack_m=0.02, travel_m=0.08)):
        np.testing.assert_array_equal(grid(-xs, -vs, p), -grid(xs, vs, p))


@pytest.mark.parametrize(
    "p",
    [DEFAULT, replace(DEFAULT, slack_m=0.0), replace(DEFAULT, slack_m=0.002)],
    ids=["default", "no-slack", "2mm-slack"],
)
def test_continuous_in_displacement(p):
    """Neighbouring samples on a 1 um grid differ by at most the tangent-stiffness bound times the
    step. Without the damping ramp the step at the slack edge would be c v (3 kN at 0.1 m/s)
    against a bound of about 100 N here."""
    dx = 1e-6
    xs = np.arange(-0.09, 0.09 + dx / 2, dx)
    for v in (0.0, 0.002, -0.004, 0.0075, 0.05, -0.1):
        jumps = np.abs(np.diff(grid(xs, v, p)))
        assert jumps.max() <= coupler_stiffness_bound(p, v) * dx * (1 + 1e-9) + 1e-6, v


@pytest.mark.parametrize("x", [-0.08, -0.03, -0.0006, 0.0006, 0.001, 0.02, 0.0595, 0.07])
def test_continuous_in_velocity(x):
    dv = 1e-6
    vs = np.arange(-0.05, 0.05 + dv / 2, dv)
    jumps = np.abs(np.diff(grid(np.full(vs.shape, x), vs)))
    assert jumps.max() <= coupler_damping_bound(DEFAULT) * dv * (1 + 1e-9) + 1e-6


def test_bounds_with_defaults():
    # f_L'(x_t) = 3 F_t / x_t - 2 k0 = 30.3 MN/m < k_lock = 80 MN/m
    assert 3 * 0.8e6 / 0.0595 - 2 * 5e6 == pytest.approx(3.0336e7, rel=1e-4)
    assert coupler_stiffness_bound(DEFAULT) == 8.0e7
    assert coupler_stiffness_bound(replace(DEFAULT, lockup_stiffness_npm=2e7)) == pytest.approx(3.0336e7, rel=1e-4)
    assert coupler_stiffness_bound(DEFAULT, 0.01) == pytest.approx(8.0e7 + 3e4 * 0.01 / 2e-4)
    assert coupler_damping_bound(DEFAULT) == pytest.approx(3e4 + 0.75 * 0.4 * 0.8e6 / 0.0075)
    # the tangent stiffness on the loading branch really reaches the analytic value at the travel
    p = replace(DEFAULT, damping_nspm=0.0)
    h = 1e-7
    x = 0.060 - 2 * h
    k_fd = (draft_gear_force_scalar(x + h, 1.0, p) - draft_gear_force_scalar(x - h, 1.0, p)) / (2 * h)
    assert k_fd == pytest.approx(3 * 0.8e6 / 0.0595 - 2 * 5e6, rel=1e-4)


def test_lockup_stiffness_beyond_the_travel():
    p = DEFAULT
    h = 1e-6
    for v in (0.0, 0.1, -0.1):
        for x in (0.0605, 0.065, 0.08):
            k_fd = (draft_gear_force_scalar(x + h, v, p) - draft_gear_force_scalar(x - h, v, p)) / (2 * h)
            assert k_fd == pytest.approx(p.lockup_stiffness_npm, rel=1e-6)
            k_fd = (draft_gear_force_scalar(-x + h, -v, p) - draft_gear_force_scalar(-x - h, -v, p)) / (2 * h)
            assert k_fd == pytest.approx(p.lockup_stiffness_npm, rel=1e-6)
    # inside the travel the tangent is far softer
    k_in = (draft_gear_force_scalar(0.03 + h, 0.0, p) - draft_gear_force_scalar(0.03 - h, 0.0, p)) / (2 * h)
    assert k_in < 0.2 * p.lockup_stiffness_npm


def _cycle_work(p, amplitude, frequency, n=200_000):
    """int F dx over one cycle of x = X sin(2 pi f t) (trapezoidal in time)."""
    t = np.linspace(0.0, 1.0 / frequency, n + 1)
    omega = 2 * math.pi * frequency
    x = amplitude * np.sin(omega * t)
    v = amplitude * omega * np.cos(omega * t)
    f = grid(x, v, p)
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x)))


def test_cycle_dissipates_the_area_between_loading_and_unloading():
    """x = X sin(2 pi f t), X = 50 mm, f = 1 Hz (|v| up to 0.31 m/s >> v_t, so the switch band
    is crossed only near the turning points). Without damping int F dx equals the area between
    the curves, 2 (1 - eta) int_0^X_e f_L = 2 (1 - eta)(k0 X_e^2/2 + k3 X_e^4/4); with damping
    the damper adds c int v^2 dt = c X^2 omega pi (less the part inside the slack and ramp)."""
    p0 = replace(DEFAULT, damping_nspm=0.0)
    x_amp, x_e = 0.05, 0.0495
    area = 2 * 0.4 * (0.5 * 5e6 * x_e**2 + 0.25 * p0.hardening_npm3 * x_e**4)
    assert hysteresis_energy_per_cycle_j(p0, x_amp) == pytest.approx(area, rel=1e-14)
    assert area == pytest.approx(7.76e3, rel=1e-3)
    work = _cycle_work(p0, x_amp, 1.0)
    assert work > 0.0
    assert work == pytest.approx(area, rel=1e-3)
    damper = 3e4 * x_amp**2 * (2 * math.pi) * math.pi
    work_damped = _cycle_work(DEFAULT, x_amp, 1.0)
    assert work_damped == pytest.approx(area + damper, rel=5e-3)
    assert work_damped > work


def test_slow_cycle_dissipation_vanishes_in_proportion_to_speed():
    """The switch is by velocity, not by a stored state. While |v| < v_t, w ~ 1/2 + (3/4) z and the
    blended force carries a viscous-like part (1 - eta)(3/4)(v / v_t) f_L, so a slow cycle
    dissipates W ~ (3 (1 - eta) / (4 v_t)) int f_L(|x_e|) v^2 dt, proportional to the frequency,
    and the hysteresis loop closes as f -> 0."""
    p0 = replace(DEFAULT, damping_nspm=0.0)
    full = hysteresis_energy_per_cycle_j(p0, 0.02)
    works = {}
    for f in (0.001, 0.005, 0.01):  # |v| <= 2 pi f X = 0.13 to 1.3 mm/s, inside the 7.5 mm/s band
        works[f] = _cycle_work(p0, 0.02, f, n=50_000)
        t = np.linspace(0.0, 1.0 / f, 50_001)
        x = 0.02 * np.sin(2 * math.pi * f * t)
        v = 0.02 * 2 * math.pi * f * np.cos(2 * math.pi * f * t)
        g = np.clip(np.abs(x) - 0.0005, 0.0, None)
        integrand = p0.loading_force_n(g) * v**2
        viscous_like = 0.75 * 0.4 / 0.0075 * float(np.sum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(t)))
        assert works[f] == pytest.approx(viscous_like, rel=2e-2)  # the z^3 term of w is below 1 %
    assert works[0.01] / works[0.005] == pytest.approx(2.0, rel=2e-2)
    assert 0.0 < works[0.001] < 0.02 * full


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(slack_m=-0.001), r"DraftGearParams\.slack_m = -0\.001 m is outside the allowed range \[0, 0\.05\]"),
        (dict(slack_m=0.04, travel_m=0.015), r"DraftGearParams\.travel_m = 0\.015 m .*slack_m/2"),
        (dict(travel_m=0.3), r"DraftGearParams\.travel_m = 0\.3 m is outside the allowed range \[0\.01, 0\.2\]"),
        (dict(initial_stiffness_npm=0.0), r"DraftGearParams\.initial_stiffness_npm"),
        (dict(force_at_travel_n=2e5), r"DraftGearParams\.force_at_travel_n = 200000 N .*harden"),
        (dict(unloading_ratio=0.0), r"DraftGearParams\.unloading_ratio = 0 is outside the allowed range \(0, 1\]"),
        (dict(unloading_ratio=1.2), r"DraftGearParams\.unloading_ratio"),
        (dict(switch_velocity_mps=0.0), r"DraftGearParams\.switch_velocity_mps"),
        (dict(damping_nspm=-1.0), r"DraftGearParams\.damping_nspm"),
        (dict(damping_engagement_m=0.0), r"DraftGearParams\.damping_engagement_m"),
        (dict(lockup_stiffness_npm=-5.0), r"DraftGearParams\.lockup_stiffness_npm"),
        (dict(capacity_n=0.0), r"DraftGearParams\.capacity_n"),
        (dict(travel_m=float("nan")), r"DraftGearParams\.travel_m"),
    ],
)
def test_parameter_validation_messages(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        DraftGearParams(**kwargs)


def test_unloading_ratio_one_is_elastic():
    p = replace(DEFAULT, unloading_ratio=1.0, damping_nspm=0.0)
    assert abs(_cycle_work(p, 0.05, 1.0, n=20_000)) < 1e-6 * hysteresis_energy_per_cycle_j(DEFAULT, 0.05)
