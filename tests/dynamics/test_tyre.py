"""Magic Formula: closed-form peaks, symmetry, MF 5.2 against an independent evaluation."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from platoon_env._validation import ParameterError
from platoon_env.dynamics.tyre import (
    SIMPLE_SURFACE_BCDE,
    MagicFormulaParams,
    load_dependence_limit,
    magic_formula_fx_reference,
    magic_formula_fx_scalar,
    slip_stiffness_n,
)

KAPPA = np.linspace(-1.0, 1.0, 200001)


def _fast(kappa, fz, p):
    return np.array([magic_formula_fx_scalar(k, fz, p) for k in np.atleast_1d(kappa)])


@pytest.mark.parametrize("surface", ["wet", "snow", "ice"])
def test_peak_of_simple_sets_with_e_equal_one_is_closed_form(surface):
    """With E = 1 the formula is D sin(C atan(atan(B k))): the peak D Fz is at B k = tan(tan(pi / 2C))."""
    b, c, d, e = SIMPLE_SURFACE_BCDE[surface]
    assert e == 1.0
    p = MagicFormulaParams.simple(surface)
    fz = 4000.0
    k_peak = math.tan(math.tan(math.pi / (2 * c))) / b
    fx = _fast(KAPPA[KAPPA > 0][::10], fz, p)
    k_num = KAPPA[KAPPA > 0][::10][np.argmax(fx)]
    assert abs(k_num - k_peak) < 2e-4
    assert abs(fx.max() / (d * fz) - 1.0) < 1e-7
    # the kernel's sin is within 3.4e-9 of libm's, so the peak is D Fz to 1e-8
    assert abs(magic_formula_fx_scalar(k_peak, fz, p) / (d * fz) - 1.0) < 1e-8


def test_peak_of_dry_set_solves_the_peak_condition():
    """E != 1: the peak is where B k (1 - E) + E atan(B k) = tan(pi / 2C)."""
    b, c, d, e = SIMPLE_SURFACE_BCDE["dry"]
    p = MagicFormulaParams.simple("dry")
    target = math.tan(math.pi / (2 * c))
    bk = brentq(lambda y: y * (1 - e) + e * math.atan(y) - target, 1e-6, 50.0)
    k_peak = bk / b
    assert abs(magic_formula_fx_scalar(k_peak, 5000.0, p) / (d * 5000.0) - 1.0) < 1e-8
    for dk in (-0.01, 0.01):
        assert magic_formula_fx_scalar(k_peak + dk, 5000.0, p) < d * 5000.0


@pytest.mark.parametrize(
    "params", [MagicFormulaParams.simple(s) for s in SIMPLE_SURFACE_BCDE] + [MagicFormulaParams(phx1=0.0, phx2=0.0)]
)
def test_odd_symmetry(params):
    k = np.linspace(0.0, 0.8, 801)
    np.testing.assert_allclose(_fast(-k, 3500.0, params), -_fast(k, 3500.0, params), rtol=0, atol=1e-9)


def _mf52_independent(kappa, fz):
    """MF 5.2 written out again from Pacejka (2006) Table A3.1, 205/60R15, with math only."""
    fz0 = 4000.0
    dfz = (fz - fz0) / fz0
    c = 1.685
    mu = 1.210 - 0.037 * dfz
    d = mu * fz
    kx = kappa + (-0.002 + 0.002 * dfz)
    e = min(1.0, 0.344 + 0.095 * dfz - 0.020 * dfz**2)
    k = fz * (21.51 - 0.163 * dfz) * math.exp(0.245 * dfz)
    b = k / (c * d)
    return d * math.sin(c * math.atan(b * kx - e * (b * kx - math.atan(b * kx))))


def test_mf52_against_independent_evaluation_at_tabulated_points():
    p = MagicFormulaParams()
    for fz in (1000.0, 4000.0, 6500.0, 9000.0):
        for kappa in (-0.5, -0.12, -0.03, 0.0, 0.004, 0.05, 0.11, 0.3, 1.0):
            exact = _mf52_independent(kappa, fz)
            assert abs(magic_formula_fx_scalar(kappa, fz, p) - exact) <= 1e-6 * p.pdx1 * fz
            assert abs(float(magic_formula_fx_reference(kappa, fz, p)) - exact) <= 1e-9 * fz


def test_fast_kernel_formula_within_1e_minus_6_of_exact_everywhere():
    rng = np.random.default_rng(3)
    # the shipped sets, plus E's drive/brake asymmetry, a vertical shift, and loads past the clamp
    # and sets whose load clamp is tighter than 11 Fz0 (steep stiffness or peak load dependence)
    sets = [
        MagicFormulaParams(),
        MagicFormulaParams(pex4=0.3, pvx1=0.02, pvx2=-0.01, friction_scale=0.6),
        MagicFormulaParams(pkx3=1.0),
        MagicFormulaParams(pkx3=-0.8),
        MagicFormulaParams(pdx2=-0.3),
    ]
    for p in sets + [MagicFormulaParams.simple(s) for s in SIMPLE_SURFACE_BCDE]:
        kappa = np.concatenate([rng.uniform(-1, 1, 3000), rng.normal(0, 0.02, 3000)])
        fz = rng.uniform(50.0, 50000.0, kappa.size)
        fast = np.array([magic_formula_fx_scalar(k, f, p) for k, f in zip(kappa, fz, strict=True)])
        exact = magic_formula_fx_reference(kappa, fz, p)
        peak = p.pdx1 * fz * p.friction_scale * 1.2
        assert np.max(np.abs(fast - exact) / peak) < 1e-6


def test_slip_stiffness_is_the_initial_slope():
    p = MagicFormulaParams(phx1=0.0, phx2=0.0)
    for fz in (2000.0, 4000.0, 8000.0):
        h = 1e-6
        slope = (magic_formula_fx_scalar(h, fz, p) - magic_formula_fx_scalar(-h, fz, p)) / (2 * h)
        assert abs(slope / slip_stiffness_n(fz, p) - 1.0) < 1e-5


def test_no_load_no_force_and_wet_below_dry():
    assert magic_formula_fx_scalar(0.1, 0.0, MagicFormulaParams()) == 0.0
    assert magic_formula_fx_scalar(0.1, -50.0, MagicFormulaParams()) == 0.0
    for k in (0.05, 0.1, 0.3):
        assert magic_formula_fx_scalar(k, 4000, MagicFormulaParams.mf52("wet")) < magic_formula_fx_scalar(
            k, 4000, MagicFormulaParams()
        )
    # friction scaling moves the peak force, not the slip stiffness
    assert (
        abs(slip_stiffness_n(4000, MagicFormulaParams.mf52("ice")) / slip_stiffness_n(4000, MagicFormulaParams()) - 1)
        < 1e-12
    )


def test_invalid_coefficients_are_named():
    with pytest.raises(ParameterError, match=r"MagicFormulaParams\.pcx1 = 3.5 is outside the allowed range \(0, 3\]"):
        MagicFormulaParams(pcx1=3.5)
    with pytest.raises(ParameterError, match=r"surface = 'mud' is not one of the allowed values"):
        MagicFormulaParams.simple("mud")


def test_load_clamp_keeps_exp_in_its_domain_and_the_peak_positive():
    p = MagicFormulaParams()
    assert load_dependence_limit(p.pdx1, p.pdx2, p.pkx3) == 10.0  # the shipped set: 11 Fz0
    assert load_dependence_limit(1.21, -0.037, 1.0) == pytest.approx(2.5)  # |pKx3 dfz| <= 2.5
    assert load_dependence_limit(1.21, -0.037, -0.5) == pytest.approx(5.0)
    assert load_dependence_limit(1.21, -0.3, 0.0) == pytest.approx(0.5 * 1.21 / 0.3)  # Dx >= pDx1 / 2
    # beyond the clamp the load dependence is frozen: the force grows in proportion to the load
    q = MagicFormulaParams(pkx3=1.0)
    f1, f2 = (magic_formula_fx_scalar(0.05, fz, q) for fz in (3.5 * q.fz0_n, 7.0 * q.fz0_n))
    assert f2 / f1 == pytest.approx(2.0, rel=1e-12)


def test_slip_stiffness_exponent_beyond_the_exp_domain_is_refused():
    with pytest.raises(ParameterError, match=r"pkx3.*\[-2\.5, 2\.5\]"):
        MagicFormulaParams(pkx3=3.0)
