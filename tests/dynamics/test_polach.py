"""Tests of the Polach creep force, the Hertz contact patch and Kalker's c11.

Notation: s creepage, V vehicle speed, w = s V slip velocity, Q wheel load, a (rolling direction)
and b (lateral) contact semi-axes, G shear modulus, mu(w) = mu0((1 - A) exp(-B|w|) + A),
eps = G pi a b c11 |s| / (4 Q mu), h(eps) = kA eps/(1 + (kA eps)^2) + atan(kS eps) and
F = (2 Q mu / pi) h(eps) sgn(s).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from scipy.special import ellipe, ellipk, ellipkm1

from platoon_env.dynamics.polach import (
    CONSTANT_SEMI_AXIS_M,
    KALKER_C11_FIT_RANGE,
    POLACH_DRY,
    POLACH_KERNEL_FIELDS,
    POLACH_WET,
    ParameterError,
    PolachParams,
    _elliptic_agm,
    contact_patch,
    contact_semi_axes,
    hertz_coefficients_mn,
    hertz_semi_axes,
    kalker_c11,
    kalker_c11_fit,
    kalker_c11_table,
    polach_creep_force,
    polach_creep_force_and_slope,
    polach_creep_force_reference,
    polach_creep_slope,
    polach_initial_slope_n,
)

# A representative metro wheel: 53.3 t / 8 wheels ~ 65 kN, a 6 mm x 5 mm patch, c11 = 4.3.
Q = 65.0e3
A_M = 6.0e-3
B_M = 5.0e-3
C11 = 4.3


def force(s, v, p=POLACH_DRY, q=Q, a=A_M, b=B_M, c11=C11):
    """F at creepage s and vehicle speed v (slip velocity s v)."""
    return polach_creep_force(s, s * v, q, a, b, c11, *p.kernel_args())


def slope(s, v, p=POLACH_DRY, q=Q, a=A_M, b=B_M, c11=C11):
    return polach_creep_slope(s, v, q, a, b, c11, *p.kernel_args())


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


def test_polach_sets_are_the_published_ones():
    assert (POLACH_DRY.k_a, POLACH_DRY.k_s, POLACH_DRY.mu0, POLACH_DRY.a_ratio, POLACH_DRY.b_sm) == (
        1.00,
        0.40,
        0.55,
        0.40,
        0.60,
    )
    assert (POLACH_WET.k_a, POLACH_WET.k_s, POLACH_WET.mu0, POLACH_WET.a_ratio, POLACH_WET.b_sm) == (
        0.30,
        0.10,
        0.30,
        0.40,
        0.20,
    )
    assert PolachParams.dry() == POLACH_DRY and PolachParams.wet() == POLACH_WET
    assert POLACH_DRY.shear_modulus_pa == 8.4e10 and POLACH_DRY.poisson == 0.28
    assert POLACH_KERNEL_FIELDS == ("k_a", "k_s", "mu0", "a_ratio", "b_sm", "shear_modulus_pa")
    assert POLACH_DRY.kernel_args() == (1.0, 0.4, 0.55, 0.4, 0.6, 8.4e10)
    np.testing.assert_array_equal(POLACH_WET.as_array(), [0.3, 0.1, 0.3, 0.4, 0.2, 8.4e10])
    assert POLACH_DRY.friction_coefficient(0.0) == pytest.approx(0.55)
    assert POLACH_DRY.friction_coefficient(1e9) == pytest.approx(0.22)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(k_a=1.0, k_s=1.2, mu0=0.5, a_ratio=0.4, b_sm=0.6), "PolachParams.k_s"),  # kS > kA
        (dict(k_a=0.3, k_s=0.4, mu0=0.5, a_ratio=0.4, b_sm=0.6), "PolachParams.k_s"),
        (dict(k_a=1.1, k_s=0.4, mu0=0.5, a_ratio=0.4, b_sm=0.6), "PolachParams.k_a"),
        (dict(k_a=1.0, k_s=0.0, mu0=0.5, a_ratio=0.4, b_sm=0.6), "PolachParams.k_s"),
        (dict(k_a=1.0, k_s=0.4, mu0=0.0, a_ratio=0.4, b_sm=0.6), "PolachParams.mu0"),
        (dict(k_a=1.0, k_s=0.4, mu0=0.5, a_ratio=1.5, b_sm=0.6), "PolachParams.a_ratio"),
        (dict(k_a=1.0, k_s=0.4, mu0=0.5, a_ratio=0.4, b_sm=-0.1), "PolachParams.b_sm"),
        (dict(k_a=1.0, k_s=0.4, mu0=0.5, a_ratio=0.4, b_sm=0.6, poisson=0.5), "PolachParams.poisson"),
        (dict(k_a=1.0, k_s=0.4, mu0=float("nan"), a_ratio=0.4, b_sm=0.6), "PolachParams.mu0"),
    ],
)
def test_parameter_errors_name_the_field_value_and_range(kwargs, field):
    with pytest.raises(ParameterError, match=field) as info:
        PolachParams(**kwargs)
    assert "allowed range" in str(info.value)


# --------------------------------------------------------------------------------------------
# Hertz contact patch
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kp", [1.0, 0.999999, 0.95, 0.7, 0.4, 0.1, 1e-3])
def test_elliptic_integrals_match_scipy(kp):
    k, s_over_e2 = _elliptic_agm(kp)
    e2 = 1.0 - kp * kp
    # scipy's argument is the parameter m = e^2; ellipkm1 takes 1 - m = kp^2 without rounding.
    assert k == pytest.approx(ellipkm1(kp * kp), rel=1e-13)
    assert k * (1.0 - e2 * s_over_e2) == pytest.approx(ellipe(e2), rel=1e-13)


# Timoshenko and Goodier, Theory of Elasticity (3rd ed.), section 140: theta [deg] -> (m, n).
TIMOSHENKO_MN = {
    30: (2.731, 0.493),
    40: (2.136, 0.567),
    50: (1.754, 0.641),
    60: (1.486, 0.717),
    70: (1.284, 0.802),
    80: (1.128, 0.893),
    90: (1.000, 1.000),
}


@pytest.mark.parametrize("theta_deg", sorted(TIMOSHENKO_MN))
def test_hertz_coefficients_match_the_classical_table(theta_deg):
    m, n = hertz_coefficients_mn(math.cos(math.radians(theta_deg)))
    m_tab, n_tab = TIMOSHENKO_MN[theta_deg]
    assert m == pytest.approx(m_tab, abs=2.5e-3)  # the table has three decimals
    assert n == pytest.approx(n_tab, abs=2.5e-3)


def _e_star(g=8.4e10, nu=0.28):
    return 2.0 * g * (1.0 + nu) / (2.0 * (1.0 - nu * nu))


def test_hertz_semi_axes_satisfy_the_hertz_equations():
    """Independent check: put the computed (a, b) into Johnson's equations (scipy's K, E).

    With p0 = 3 Q / (2 pi a b), e^2 = 1 - (b/a)^2 (a >= b):
    A = p0 b (K - E) / (E* a^2 e^2),  B = p0 b ((a/b)^2 E - K) / (E* a^2 e^2),
    where A = 1/(2 R_wheel) (rolling direction) and B = 1/(2 R_crown) for a flat tread.
    """
    for q in (20e3, 65e3, 120e3):
        a, b = hertz_semi_axes(q)
        assert a > b > 0.0  # longer along the rolling direction: A = 1.19 < B = 1.67 1/m
        e2 = 1.0 - (b / a) ** 2
        k_, e_ = ellipk(e2), ellipe(e2)
        p0 = 3.0 * q / (2.0 * math.pi * a * b)
        common = p0 * b / (_e_star() * a * a * e2)
        assert common * (k_ - e_) == pytest.approx(0.5 / 0.42, rel=1e-9)
        assert common * ((a / b) ** 2 * e_ - k_) == pytest.approx(0.5 / 0.30, rel=1e-9)


def test_hertz_semi_axes_circle_scaling_swap_and_no_contact():
    # Equal curvatures: circular patch a^3 = 3 Q R / (4 E*), R = 0.3 m.
    a, b = hertz_semi_axes(50e3, 0.3, 0.3)
    r_circle = (3.0 * 50e3 * 0.3 / (4.0 * _e_star())) ** (1.0 / 3.0)
    assert a == pytest.approx(r_circle, rel=1e-12) and b == pytest.approx(r_circle, rel=1e-12)
    # a, b ~ Q^(1/3)
    a1, b1 = hertz_semi_axes(10e3)
    a8, b8 = hertz_semi_axes(80e3)
    assert a8 / a1 == pytest.approx(2.0, rel=1e-12) and b8 / b1 == pytest.approx(2.0, rel=1e-12)
    # A flat rail crown (large radius) makes the patch long laterally: a < b.
    a, b = hertz_semi_axes(65e3, 0.42, 2.0)
    assert a < b
    # Metro default, documented numbers.
    a, b = hertz_semi_axes(65e3)
    assert a == pytest.approx(5.91e-3, abs=0.01e-3) and b == pytest.approx(4.72e-3, abs=0.01e-3)
    assert hertz_semi_axes(0.0) == (0.0, 0.0)
    assert hertz_semi_axes(-5.0) == (0.0, 0.0)
    with pytest.raises(ValueError):
        hertz_semi_axes(65e3, 0.42, 0.3, -0.2)  # concave tread tighter than the crown: no Hertz contact


def test_constant_semi_axes_option_and_contact_patch():
    assert contact_semi_axes(65e3, "constant") == (CONSTANT_SEMI_AXIS_M, CONSTANT_SEMI_AXIS_M) == (0.006, 0.006)
    assert contact_semi_axes(65e3) == hertz_semi_axes(65e3)
    with pytest.raises(ParameterError, match="contact_semi_axes.model"):
        contact_semi_axes(65e3, "fastsim")
    # a concave worn tread flatter than the crown conforms more: the patch widens laterally
    a_worn, b_worn = contact_semi_axes(65e3, wheel_transverse_radius_m=-1.0)
    assert b_worn > hertz_semi_axes(65e3)[1]
    for bad in (-0.2, 0.0):
        with pytest.raises(ParameterError, match="contact_semi_axes.wheel_transverse_radius_m"):
            contact_semi_axes(65e3, wheel_transverse_radius_m=bad)
    a, b, c11 = contact_patch(65e3, POLACH_DRY)
    assert c11 == pytest.approx(kalker_c11_table(a / b, 0.28))
    assert contact_patch(65e3, POLACH_DRY, c11_source="fit")[2] == pytest.approx(kalker_c11(a / b))
    assert contact_patch(65e3, POLACH_DRY, model="constant")[2] == pytest.approx(kalker_c11_table(1.0, 0.28))


# --------------------------------------------------------------------------------------------
# Kalker c11
# --------------------------------------------------------------------------------------------

# Kalker (1990), Table E3, c11, written out here independently of the module's copy:
# (a/b, nu) -> c11. Right half of the table is indexed by b/a in the source.
KALKER_POINTS = {
    (0.1, 0.25): 3.31,
    (0.5, 0.25): 3.62,
    (1.0, 0.25): 4.12,
    (1.0 / 0.5, 0.25): 5.10,
    (1.0 / 0.1, 0.25): 11.7,
    (0.3, 0.0): 2.68,
    (1.0, 0.0): 3.40,
    (1.0 / 0.8, 0.5): 5.42,
    (0.6, 0.5): 4.91,
}


@pytest.mark.parametrize("key", sorted(KALKER_POINTS))
def test_kalker_table_reproduces_tabulated_values(key):
    g, nu = key
    assert kalker_c11_table(g, nu) == pytest.approx(KALKER_POINTS[key], abs=1e-12)


def test_kalker_table_interpolates_between_nodes():
    # Halfway between a/b = 0.5 and 0.6 at nu = 0.25: (3.62 + 3.72)/2.
    assert kalker_c11_table(0.55, 0.25) == pytest.approx(3.67, abs=1e-12)
    # Halfway in b/a between 1/0.5 and 1/0.4 at nu = 0.25: (5.10 + 5.57)/2.
    assert kalker_c11_table(1.0 / 0.45, 0.25) == pytest.approx(5.335, abs=1e-12)
    with pytest.raises(ParameterError, match="kalker_c11_table.a_over_b"):
        kalker_c11_table(12.0)
    with pytest.raises(ParameterError, match="kalker_c11_table.poisson"):
        kalker_c11_table(1.0, 0.6)


def test_kalker_fit_formula_and_validity_range():
    assert kalker_c11(1.0) == pytest.approx(0.32955 + 0.48538 + 3.4992, rel=1e-15)
    assert kalker_c11(0.5) == pytest.approx(0.32955 * 0.25 + 0.48538 * 0.5 + 3.4992, rel=1e-15)
    assert KALKER_C11_FIT_RANGE == (0.1, 1.3)
    for bad in (0.05, 1.5, 10.0, float("nan")):
        with pytest.raises(ParameterError, match="kalker_c11.a_over_b"):
            kalker_c11(bad)


def test_kalker_fit_stands_for_poisson_0_3_and_diverges_beyond_its_range():
    """The documented accuracy of the fit against Kalker's table."""
    for g in np.linspace(0.1, 1.0, 19):
        assert kalker_c11_fit(g) == pytest.approx(kalker_c11_table(g, 0.30), rel=4e-3)
    for g in np.linspace(1.0, 1.3, 7):
        assert kalker_c11_fit(g) == pytest.approx(kalker_c11_table(g, 0.30), rel=2e-2)
    for g in np.linspace(0.1, 1.3, 25):
        ratio = kalker_c11_fit(g) / kalker_c11_table(g, 0.28)
        assert 1.015 < ratio < 1.037
    assert kalker_c11_fit(2.0) / kalker_c11_table(2.0, 0.30) > 1.09
    assert kalker_c11_fit(10.0) / kalker_c11_table(10.0, 0.30) > 3.0


# --------------------------------------------------------------------------------------------
# Creep force
# --------------------------------------------------------------------------------------------


def _hand_force(s, w, q, a, b, c11, ka, ks, mu0, ar, bsm, g):
    """The law written out with ``math`` only, term by term."""
    friction = mu0 * ((1.0 - ar) * math.exp(-bsm * abs(w)) + ar)
    gradient = g * math.pi * a * b * c11 * abs(s) / (4.0 * q * friction)
    adhesion_term = (ka * gradient) / (1.0 + (ka * gradient) ** 2)
    slip_term = math.atan(ks * gradient)
    magnitude = 2.0 * q * friction / math.pi * (adhesion_term + slip_term)
    return (magnitude if s >= 0.0 else -magnitude), friction, gradient


# (s, w, Q, a, b, c11, kA, kS, mu0, A, B, G) -> (mu, eps, F), the last three evaluated with
# 30-digit arithmetic (mpmath) when the test was written.
HAND_POINTS = [
    (
        (0.001, 0.02, 65e3, 6e-3, 5e-3, 4.3, 1.0, 0.4, 0.55, 0.4, 0.6, 8.4e10),
        (0.54606366524443712, 0.23977408440841559, 7284.036222172716),
    ),
    (
        (0.004, 0.08, 65e3, 6e-3, 5e-3, 4.3, 1.0, 0.4, 0.55, 0.4, 0.6, 8.4e10),
        (0.53453414973557661, 0.97978335286872034, 19319.141754557536),
    ),
    (
        (-0.02, -0.4, 65e3, 6e-3, 5e-3, 4.3, 1.0, 0.4, 0.55, 0.4, 0.6, 8.4e10),
        (0.47958719415196267, 5.4601923053517227, -26168.732456279974),
    ),
    (
        (0.15, 3.0, 60e3, 5.9e-3, 4.7e-3, 4.47, 1.0, 0.4, 0.55, 0.4, 0.6, 8.4e10),
        (0.27454863311312359, 74.464157976465313, 16261.775800403419),
    ),
    (
        (0.01, 0.2, 65e3, 6e-3, 5e-3, 4.3, 0.3, 0.1, 0.3, 0.4, 0.2, 8.4e10),
        (0.29294209904741817, 4.4695492996209698, 10904.434456296656),
    ),
]


@pytest.mark.parametrize("args, expected", HAND_POINTS)
def test_force_at_hand_evaluated_points(args, expected):
    mu_x, eps_x, f_x = expected
    f_hand, mu_hand, eps_hand = _hand_force(*args)
    assert mu_hand == pytest.approx(mu_x, rel=1e-14)
    assert eps_hand == pytest.approx(eps_x, rel=1e-14)
    assert f_hand == pytest.approx(f_x, rel=1e-13)
    assert polach_creep_force(*args) == pytest.approx(f_x, rel=1e-13)
    assert float(polach_creep_force_reference(*args)) == pytest.approx(f_x, rel=1e-13)


def test_kernel_matches_numpy_reference_on_a_grid():
    s = np.concatenate([-np.geomspace(1e-6, 1.0, 40), [0.0], np.geomspace(1e-6, 1.0, 40)])
    for p in (POLACH_DRY, POLACH_WET):
        for v in (0.0, 3.0, 25.0):
            ref = polach_creep_force_reference(s, s * v, Q, A_M, B_M, C11, *p.kernel_args())
            got = np.array([force(x, v, p) for x in s])
            np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-9)


def test_initial_slope_is_half_sum_of_reduction_factors_times_kalker():
    """Derivation. With C = G pi a b c11 / (4 Q), eps = C |s| / mu and, for small eps,
    kA eps/(1 + (kA eps)^2) = kA eps + O(eps^3), atan(kS eps) = kS eps + O(eps^3), so
    F = (2 Q mu / pi)(kA + kS) C s / mu + O(s^2) = (kA + kS)/2 * G a b c11 * s + O(s^2)
    (mu drops out; the O(s^2) comes from mu(w) and vanishes at V = 0, where the error is O(s^3)).
    For kA = kS = 1 this is Kalker's linear theory F = f11 s, f11 = G a b c11.
    """
    for p in (POLACH_DRY, POLACH_WET):
        expected = 0.5 * (p.k_a + p.k_s) * p.shear_modulus_pa * A_M * B_M * C11
        assert polach_initial_slope_n(A_M, B_M, C11, p) == pytest.approx(expected, rel=1e-15)
        for v in (0.0, 10.0, 40.0):
            assert slope(0.0, v, p) == pytest.approx(expected, rel=1e-14)
            h = 1e-9
            assert (force(h, v, p) - force(-h, v, p)) / (2 * h) == pytest.approx(expected, rel=1e-6)
    kalker = PolachParams(k_a=1.0, k_s=1.0, mu0=0.55, a_ratio=0.4, b_sm=0.6)
    f11 = 8.4e10 * A_M * B_M * C11
    assert slope(0.0, 20.0, kalker) == pytest.approx(f11, rel=1e-14)
    assert force(1e-7, 0.0, kalker) == pytest.approx(f11 * 1e-7, rel=1e-9)


def test_slope_matches_central_difference():
    s_values = np.concatenate([-np.geomspace(1e-5, 0.8, 25), np.geomspace(1e-5, 0.8, 25)])
    for p in (POLACH_DRY, POLACH_WET):
        for q, a, b in ((Q, A_M, B_M), (30e3, 0.004, 0.005)):
            for v in (0.0, 2.0, 30.0):
                for s in s_values:
                    h = 1e-6 * abs(s)
                    fd = (force(s + h, v, p, q, a, b) - force(s - h, v, p, q, a, b)) / (2 * h)
                    exact = slope(s, v, p, q, a, b)
                    scale = max(abs(exact), 1e-3 * slope(0.0, v, p, q, a, b))  # slope passes zero at the peak
                    assert abs(fd - exact) <= 1e-6 * scale, (p, q, v, s, fd, exact)


def test_force_and_slope_is_consistent_with_the_slip_velocity_form():
    args = POLACH_DRY.kernel_args()
    for s in (-0.3, -0.004, 0.0, 1e-4, 0.02, 0.5):
        for v in (0.0, 5.0, 33.0):
            f, d = polach_creep_force_and_slope(s, v, Q, A_M, B_M, C11, *args)
            assert f == pytest.approx(polach_creep_force(s, s * v, Q, A_M, B_M, C11, *args), rel=1e-14, abs=0.0)
            assert d == polach_creep_slope(s, v, Q, A_M, B_M, C11, *args)
            # a negative speed (reversing) uses |V|
            assert polach_creep_force_and_slope(s, -v, Q, A_M, B_M, C11, *args) == (f, d)


def test_odd_symmetry_and_even_slope():
    for p in (POLACH_DRY, POLACH_WET):
        for s in np.geomspace(1e-6, 1.0, 30):
            for v in (0.0, 7.0):
                assert force(-s, v, p) == -force(s, v, p)
                assert slope(-s, v, p) == slope(s, v, p)


def test_force_stays_below_friction_times_load():
    """h(eps) <= g(kA eps) with g(x) = x/(1+x^2) + atan x (since kS <= kA and atan increases),
    and g' = 2/(1+x^2)^2 > 0 with g(inf) = pi/2, so |F| < (2 Q mu / pi)(pi/2) = mu(w) Q."""
    for p in (POLACH_DRY, POLACH_WET, PolachParams(1.0, 1.0, 0.5, 0.5, 1.0)):
        for s in np.geomspace(1e-6, 1.0, 60):
            for v in (0.0, 1.0, 30.0):
                assert abs(force(s, v, p)) < p.friction_coefficient(s * v) * Q


def test_zero_slip_velocity_supremum_is_mu0_q():
    """At V = 0 (mu = mu0) F/Q increases monotonically to mu0 without a peak. For large eps,
    x/(1+x^2) = 1/x - 1/x^3 + ... and atan y = pi/2 - 1/y + 1/(3 y^3) - ..., hence
    F/Q = mu0 [1 - (2/pi)(1/kS - 1/kA)/eps] + O(eps^-3)."""
    for p in (POLACH_DRY, POLACH_WET):
        s = np.geomspace(1e-6, 10.0, 200)
        f = np.array([force(x, 0.0, p) for x in s])
        assert np.all(np.diff(f) > 0.0)
        assert np.all(f < p.mu0 * Q)
        s_big = 50.0
        eps = p.shear_modulus_pa * math.pi * A_M * B_M * C11 * s_big / (4.0 * Q * p.mu0)
        asymptote = p.mu0 * (1.0 - (2.0 / math.pi) * (1.0 / p.k_s - 1.0 / p.k_a) / eps)
        assert force(s_big, 0.0, p) / Q == pytest.approx(asymptote, rel=1e-9)


def test_adhesion_term_alone_peaks_at_mu0_over_pi():
    """kS = 0, V = 0: F/Q = (2 mu0/pi) x/(1 + x^2), x = kA eps, maximal (1/2) at x = 1, so the
    peak is mu0/pi at eps = 1/kA, i.e. s* = 4 Q mu0 / (kA G pi a b c11)."""
    ka, mu0, g = 0.7, 0.5, 8.4e10
    res = minimize_scalar(
        lambda s: -polach_creep_force(s, 0.0, Q, A_M, B_M, C11, ka, 0.0, mu0, 0.4, 0.6, g) / Q,
        bounds=(1e-5, 0.1),
        method="bounded",
        options={"xatol": 1e-12},
    )
    assert -res.fun == pytest.approx(mu0 / math.pi, rel=1e-12)
    assert res.x == pytest.approx(4.0 * Q * mu0 / (ka * g * math.pi * A_M * B_M * C11), rel=1e-5)


def _grid_peak(v, p):
    """Peak of the njit force by a dense grid and a local refinement (no optimiser)."""
    s = np.geomspace(1e-5, 1.0, 4000)
    f = np.array([force(x, v, p) for x in s])
    i = int(np.argmax(f))
    fine = np.linspace(s[max(i - 1, 0)], s[min(i + 1, len(s) - 1)], 4001)
    ff = np.array([force(x, v, p) for x in fine])
    j = int(np.argmax(ff))
    return fine[j], ff[j]


@pytest.mark.parametrize("p", [POLACH_DRY, POLACH_WET], ids=["dry", "wet"])
def test_peak_matches_independent_maximisation_and_has_zero_slope(p):
    for v in (2.0, 20.0):
        s_grid, f_grid = _grid_peak(v, p)
        res = minimize_scalar(
            lambda s, v=v: -float(polach_creep_force_reference(s, s * v, Q, A_M, B_M, C11, *p.kernel_args())),
            bounds=(1e-5, 1.0),
            method="bounded",
            options={"xatol": 1e-12},
        )
        assert f_grid == pytest.approx(-res.fun, rel=1e-9)
        assert s_grid == pytest.approx(res.x, rel=2e-3)
        assert abs(slope(res.x, v, p)) < 1e-5 * slope(0.0, v, p)
        assert -res.fun < p.mu0 * Q


def test_peak_falls_with_speed_towards_mu0_at_standstill():
    peaks = [_grid_peak(v, POLACH_DRY)[1] / Q for v in (0.2, 1.0, 5.0, 20.0, 40.0)]
    assert all(x > y for x, y in zip(peaks, peaks[1:], strict=False))
    assert 0.52 < peaks[0] < POLACH_DRY.mu0 and 0.39 < peaks[3] < 0.42


def test_falling_branch_beyond_the_peak():
    """Beyond the peak F falls because mu(w) decays, as long as exp(-B w) still matters
    (here up to B w = 4); at very large slip mu -> A mu0 and F/Q -> A mu0 (the sliding friction),
    approached from below after a shallow minimum, because h(eps) -> pi/2 from below."""
    for p, v in ((POLACH_DRY, 20.0), (POLACH_WET, 20.0), (POLACH_DRY, 5.0)):
        s_peak, _ = _grid_peak(v, p)
        s_end = min(1.0, 4.0 / (p.b_sm * v))
        s = np.geomspace(1.2 * s_peak, s_end, 100)
        f = np.array([force(x, v, p) for x in s])
        assert np.all(np.diff(f) < 0.0)
        assert all(slope(x, v, p) < 0.0 for x in s)
    for p in (POLACH_DRY, POLACH_WET):
        assert force(2.0, 40.0, p) / Q == pytest.approx(p.a_ratio * p.mu0, rel=2e-2)
        assert force(2.0, 40.0, p) / Q < p.a_ratio * p.mu0


def test_dry_rail_gives_more_force_than_wet():
    for v in (1.0, 10.0, 30.0):
        for s in np.geomspace(1e-5, 1.0, 50):
            assert force(s, v, POLACH_DRY) > force(s, v, POLACH_WET) > 0.0


def test_no_nan_at_zero_creepage_zero_load_zero_speed():
    args = POLACH_DRY.kernel_args()
    for s in (0.0, -0.0, 0.01, -0.5):
        for q in (0.0, -1.0, 1e-9, Q):
            for v in (0.0, 15.0):
                f = polach_creep_force(s, s * v, q, A_M, B_M, C11, *args)
                fs, d = polach_creep_force_and_slope(s, v, q, A_M, B_M, C11, *args)
                assert math.isfinite(f) and math.isfinite(fs) and math.isfinite(d)
                if q <= 0.0 or s == 0.0:
                    assert f == 0.0 and fs == 0.0
                if q <= 0.0:
                    assert d == 0.0
    # Q = 0 with the Hertz patch (a = b = 0) and with the constant one.
    a0, b0 = hertz_semi_axes(0.0)
    assert polach_creep_force(0.01, 0.1, 0.0, a0, b0, C11, *args) == 0.0
    assert polach_creep_force(0.01, 0.1, 0.0, 0.006, 0.006, C11, *args) == 0.0
    ref = polach_creep_force_reference(np.array([0.0, 0.01]), 0.0, np.array([0.0, 0.0]), A_M, B_M, C11, *args)
    np.testing.assert_array_equal(ref, [0.0, 0.0])


def test_fast_polach_matches_the_exact_law():
    """The kernels' polynomial variant against the libm one over creepage, speed and load."""
    import numpy as np

    from platoon_env.dynamics.polach import (
        POLACH_DRY,
        POLACH_WET,
        polach_creep_force_and_slope,
        polach_creep_force_and_slope_fast,
    )

    rng = np.random.default_rng(11)
    for p in (POLACH_DRY, POLACH_WET):
        args = p.kernel_args()
        for _ in range(3000):
            s = rng.choice([rng.normal(0, 0.003), rng.uniform(-1, 1), rng.uniform(-50, 50)])
            v = rng.uniform(0.0, 30.0)
            q = rng.uniform(1e3, 1.2e5)
            f0, d0 = polach_creep_force_and_slope(s, v, q, 0.006, 0.0047, 4.47, *args)
            f1, d1 = polach_creep_force_and_slope_fast(s, v, q, 0.006, 0.0047, 4.47, *args)
            assert abs(f1 - f0) <= 1e-10 * p.mu0 * q
            assert abs(d1 - d0) <= 1e-9 * max(abs(d0), 1e3)
