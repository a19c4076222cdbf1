"""The adhesion-limited longitudinal force of a car and of a train (CarParams / TrainParams).

The limits are checked against the force laws themselves: the Magic Formula and Polach's law
evaluated on a fine slip grid, independently of how the methods find their peaks.
"""

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.dynamics.car_params import CarParams
from platoon_env.dynamics.polach import POLACH_DRY, POLACH_WET, polach_creep_force_reference
from platoon_env.dynamics.rail_params import TrainParams, contact_constants
from platoon_env.dynamics.tyre import MagicFormulaParams, magic_formula_fx_reference


def _mf_peak(tyre, fz):
    kappa = np.linspace(0.0, 1.0, 200001)
    return magic_formula_fx_reference(kappa, fz, tyre).max() / fz


@pytest.mark.parametrize("surface", ["dry", "wet", "snow", "ice"])
def test_car_peak_coefficient_is_the_tyre_laws_maximum_at_the_static_axle_load(surface):
    car = CarParams()
    tyre = MagicFormulaParams.mf52(surface)
    mu_f, mu_r = car.peak_friction_coefficients(surface)
    f_front, f_rear = car.static_axle_loads_n
    assert mu_f == pytest.approx(_mf_peak(tyre, f_front / 2), rel=1e-6)
    assert mu_r == pytest.approx(_mf_peak(tyre, f_rear / 2), rel=1e-6)
    # the surface replaces the tyre's scaling: a car already on the wet tyre gives the same
    wet_car = CarParams(tyre=tyre)
    assert wet_car.peak_friction_coefficients() == pytest.approx((mu_f, mu_r), rel=1e-12)
    assert wet_car.peak_friction_coefficients(surface) == pytest.approx((mu_f, mu_r), rel=1e-12)


def test_car_adhesion_limit_uses_the_driven_axles_for_traction_and_both_for_braking():
    fwd = CarParams()
    mu_f, mu_r = fwd.peak_friction_coefficients("wet")
    f_front, f_rear = fwd.static_axle_loads_n
    assert fwd.adhesion_force_limit_n("wet") == pytest.approx(mu_f * f_front, rel=1e-12)
    assert fwd.adhesion_force_limit_n("wet", braking=True) == pytest.approx(mu_f * f_front + mu_r * f_rear, rel=1e-12)
    rwd = CarParams(front_drive_share=0.0)
    assert rwd.adhesion_force_limit_n("wet") == pytest.approx(mu_r * f_rear, rel=1e-12)
    awd = CarParams(front_drive_share=0.5)
    assert awd.adhesion_force_limit_n("wet") == pytest.approx(awd.adhesion_force_limit_n("wet", braking=True))
    # about mu g for all-axle braking; wet below dry by the surfaces' peak ratio 0.82
    assert fwd.adhesion_force_limit_n("dry", braking=True) / (fwd.mass_kg * fwd.gravity_mps2) == pytest.approx(
        1.2, abs=0.01
    )
    assert fwd.adhesion_force_limit_n("wet") / fwd.adhesion_force_limit_n("dry") == pytest.approx(0.82, rel=1e-9)


def test_car_adhesion_limit_rejects_an_unknown_surface_by_name():
    with pytest.raises(ParameterError, match="friction.*allowed"):
        CarParams().adhesion_force_limit_n("gravel")


@pytest.mark.parametrize("rail, polach", [("dry", POLACH_DRY), ("wet", POLACH_WET)])
def test_train_adhesion_coefficient_is_polachs_peak_and_falls_with_speed(rail, polach):
    train = TrainParams()
    a_m, b_m, c11 = contact_constants(train.carriage, polach)
    q = 0.5 * train.carriage.static_wheelset_load_n
    previous = np.inf
    for v in (1.0, 5.0, 10.0, 20.0):
        mu = train.adhesion_coefficient(rail, v)
        s = np.linspace(1e-6, 1.0, 400001)  # a different grid from the method's
        peak = polach_creep_force_reference(s, s * v, q, a_m, b_m, c11, *polach.kernel_args()).max() / q
        assert mu == pytest.approx(peak, rel=1e-4)
        assert mu < previous and mu < polach.mu0
        previous = mu
    # wet rail holds about half of dry at speed
    assert 0.45 < train.adhesion_coefficient("wet", 20.0) / train.adhesion_coefficient("dry", 20.0) < 0.65


def test_train_adhesion_force_limit_is_the_motor_or_all_wheelset_load_times_the_peak():
    train = TrainParams(rail="wet")  # T-M-M-M-M-T
    mu = train.adhesion_coefficient(speed_mps=10.0)
    weight = train.carriage.mass_kg * train.carriage.gravity_mps2
    assert train.adhesion_force_limit_n(speed_mps=10.0) == pytest.approx(4 * mu * weight, rel=1e-12)
    assert train.adhesion_force_limit_n(braking=True, speed_mps=10.0) == pytest.approx(6 * mu * weight, rel=1e-12)
    assert train.adhesion_force_limit_n("dry", speed_mps=10.0) > train.adhesion_force_limit_n(speed_mps=10.0)
    with pytest.raises(ParameterError, match="rail"):
        train.adhesion_force_limit_n("icy")
    with pytest.raises(ParameterError, match="speed_mps"):
        train.adhesion_force_limit_n(speed_mps=300.0)
