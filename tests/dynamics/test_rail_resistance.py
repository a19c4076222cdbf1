"""Tests of the Davis running resistance and Roeckl's curving resistance."""

from __future__ import annotations

import math

import pytest

from platoon_env._validation import ParameterError
from platoon_env.dynamics.rail_resistance import (
    KMH_PER_MPS,
    ROECKL_MIN_RADIUS_M,
    STANDARD_GRAVITY_MPS2,
    DavisParams,
    davis_resistance_force_n,
    davis_resistance_n,
    roeckl_curving_resistance_n,
    roeckl_curving_resistance_n_from_curvature,
    roeckl_specific_resistance_n_per_kn,
)

METRO = DavisParams()
CAR_MASS_KG = 53.3e3


def test_metro_davis_at_80_kmh_is_1_41_kn():
    # hand value: 514 + 1.63 * 80 + 0.12 * 80^2 = 514 + 130.4 + 768 = 1412.4 N
    v = 80.0 / 3.6
    assert davis_resistance_n(v, 514.0, 1.63, 0.120) == pytest.approx(1412.4, rel=1e-12)
    assert METRO.resistance_n(v) == pytest.approx(1412.4, rel=1e-12)
    # lead car: C x 2.5 -> 514 + 130.4 + 1920 = 2564.4 N
    assert METRO.resistance_n(v, lead_car=True) == pytest.approx(2564.4, rel=1e-12)
    assert METRO.coefficients(lead_car=True) == (514.0, 1.63, pytest.approx(0.3))


def test_davis_units_are_km_per_hour_inside():
    # 10 m/s = 36 km/h: 514 + 1.63*36 + 0.12*1296 = 728.2 N
    assert davis_resistance_n(10.0, 514.0, 1.63, 0.12) == pytest.approx(728.2, rel=1e-12)
    assert KMH_PER_MPS == 3.6
    # B alone is linear in km/h, C alone quadratic
    assert davis_resistance_n(1.0, 0.0, 1.0, 0.0) == pytest.approx(3.6)
    assert davis_resistance_n(1.0, 0.0, 0.0, 1.0) == pytest.approx(12.96)


def test_davis_magnitude_is_even_and_breakaway_at_rest():
    for v in (0.0, 0.3, 12.0, 25.0):
        assert davis_resistance_n(-v, *METRO.coefficients()) == davis_resistance_n(v, *METRO.coefficients())
    assert davis_resistance_n(0.0, *METRO.coefficients()) == 514.0


def test_signed_davis_opposes_motion_and_never_pushes_a_stopped_train():
    a, b, c = METRO.coefficients()
    band = METRO.static_band_mps
    assert davis_resistance_force_n(0.0, a, b, c, band) == 0.0
    for v in (1e-6, 0.004, 0.01, 0.5, 20.0):
        f = davis_resistance_force_n(v, a, b, c, band)
        assert f < 0.0 and davis_resistance_force_n(-v, a, b, c, band) == -f
    # beyond the band the signed force is exactly -R
    assert davis_resistance_force_n(20.0, a, b, c, band) == pytest.approx(-davis_resistance_n(20.0, a, b, c), rel=1e-14)
    # inside the band A is ramped linearly: at half the band, A/2 plus the (tiny) B, C terms
    v = 0.5 * band
    assert davis_resistance_force_n(v, a, b, c, band) == pytest.approx(-(a / 2 + b * 3.6 * v + c * (3.6 * v) ** 2))
    # continuity across the band edge and through zero: the steepest slope is A / band (+ 3.6 B)
    for v0 in (band, 0.0):
        step = davis_resistance_force_n(v0 + 1e-9, a, b, c, band) - davis_resistance_force_n(v0 - 1e-9, a, b, c, band)
        assert abs(step) <= 2e-9 * (a / band + 3.6 * b) * (1 + 1e-6)
    # no band: a plain sign, still zero at rest
    assert davis_resistance_force_n(0.0, a, b, c, 0.0) == 0.0
    assert davis_resistance_force_n(1e-6, a, b, c, 0.0) == pytest.approx(-a, rel=1e-4)


def test_defaults_are_the_modified_davis_formula():
    p = DavisParams.modified_davis(CAR_MASS_KG, 4)
    assert p.a_n == pytest.approx(512.7, rel=1e-3) and p.a_n == pytest.approx(514.0, rel=5e-3)
    assert p.b_n_per_kmh == pytest.approx(1.624, rel=1e-3) and p.b_n_per_kmh == pytest.approx(1.63, rel=5e-3)
    assert p.c_n_per_kmh2 == pytest.approx(0.1202, rel=1e-3)
    # the B term is proportional to mass, the aerodynamic C term is not
    heavy = DavisParams.modified_davis(2 * CAR_MASS_KG, 4)
    assert heavy.b_n_per_kmh == pytest.approx(2 * p.b_n_per_kmh) and heavy.c_n_per_kmh2 == p.c_n_per_kmh2
    with pytest.raises(ParameterError, match="DavisParams.axles"):
        DavisParams.modified_davis(CAR_MASS_KG, 2.5)
    with pytest.raises(ParameterError, match="DavisParams.mass_kg"):
        DavisParams.modified_davis(0.0)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(a_n=-1.0), "a_n"),
        (dict(b_n_per_kmh=-0.1), "b_n_per_kmh"),
        (dict(c_n_per_kmh2=float("inf")), "c_n_per_kmh2"),
        (dict(lead_car_c_multiplier=0.5), "lead_car_c_multiplier"),
        (dict(static_band_mps=1.0), "static_band_mps"),
    ],
)
def test_davis_parameter_errors(kwargs, field):
    with pytest.raises(ParameterError, match=rf"DavisParams\.{field} = .* allowed range"):
        DavisParams(**kwargs)


def test_roeckl_hand_values():
    weight_kn = CAR_MASS_KG * 9.80665 / 1000.0  # 522.69 kN
    # R = 500 m: 650 / 445 = 1.46067 N/kN -> 763.5 N
    assert roeckl_specific_resistance_n_per_kn(500.0) == pytest.approx(650.0 / 445.0, rel=1e-15)
    assert roeckl_curving_resistance_n(CAR_MASS_KG, 500.0) == pytest.approx(1.4606741573 * weight_kn, rel=1e-9)
    assert roeckl_curving_resistance_n(CAR_MASS_KG, 500.0) == pytest.approx(763.5, abs=0.1)
    # R = 250 m: 500 / 220 = 2.27273 N/kN -> 1187.9 N
    assert roeckl_curving_resistance_n(CAR_MASS_KG, 250.0) == pytest.approx(2.2727272727 * weight_kn, rel=1e-9)
    assert roeckl_curving_resistance_n(CAR_MASS_KG, 250.0) == pytest.approx(1187.9, abs=0.1)
    # the branch switch at 300 m: the >= 300 m branch applies at exactly 300 m
    assert roeckl_specific_resistance_n_per_kn(300.0) == pytest.approx(650.0 / 245.0)
    assert roeckl_specific_resistance_n_per_kn(299.999) == pytest.approx(500.0 / 269.999)
    assert STANDARD_GRAVITY_MPS2 == 9.80665


def test_roeckl_curvature_form_matches_radius_form():
    for r in (60.0, 120.0, 250.0, 299.0, 300.0, 301.0, 500.0, 1200.0, 5000.0):
        for sign in (1.0, -1.0):  # left- and right-hand curves
            assert roeckl_curving_resistance_n_from_curvature(CAR_MASS_KG, sign / r) == pytest.approx(
                roeckl_curving_resistance_n(CAR_MASS_KG, sign * r), rel=1e-12
            )


def test_roeckl_zero_on_straight_track_and_clamped_in_tight_curves():
    assert roeckl_curving_resistance_n(CAR_MASS_KG, math.inf) == 0.0
    assert roeckl_curving_resistance_n(CAR_MASS_KG, -math.inf) == 0.0
    assert roeckl_curving_resistance_n_from_curvature(CAR_MASS_KG, 0.0) == 0.0
    assert roeckl_curving_resistance_n_from_curvature(CAR_MASS_KG, -0.0) == 0.0
    at_min = roeckl_curving_resistance_n(CAR_MASS_KG, ROECKL_MIN_RADIUS_M)
    assert at_min == pytest.approx(500.0 / 20.0 * CAR_MASS_KG * 9.80665e-3)
    for r in (30.0, 10.0, 0.0):  # the 1/(R - 30) pole is never reached
        assert roeckl_curving_resistance_n(CAR_MASS_KG, r) == at_min
    assert roeckl_curving_resistance_n_from_curvature(CAR_MASS_KG, 1.0 / 30.0) == pytest.approx(at_min)
    # resistance grows monotonically as the curve tightens (within each branch)
    radii = [5000.0, 1000.0, 500.0, 300.0]
    vals = [roeckl_specific_resistance_n_per_kn(r) for r in radii]
    assert vals == sorted(vals)
