"""The compiled car kernel against the plain NumPy reference.

The reference evaluates the Magic Formula with the NumPy twins of the kernel's polynomial
``atan``/``sin``/``exp`` (part of the model, within 2e-8 of the exact tyre law), so the two must
agree to 1e-9; a second test bounds what the polynomials change in a trajectory against
NumPy's exact functions.
"""

import numpy as np
import pytest

from platoon_env.dynamics import car_kernel as ck
from platoon_env.dynamics.car_params import CarParams
from platoon_env.dynamics.car_reference import reference_advance
from platoon_env.dynamics.tyre import MagicFormulaParams


def _scenario():
    """Two platoons of three cars: standstill launch, braking, cruising; rough road and a 3 % grade."""
    cars = [
        CarParams(),
        CarParams(mass_kg=1600.0, front_drive_share=0.5, tyre=MagicFormulaParams.simple("wet")),
        CarParams(front_drive_share=0.0, tyre=MagicFormulaParams.mf52("wet")),
    ]
    n_plat, n_car = 2, 3
    state = np.zeros((ck.N_STATE, n_plat, n_car))
    params = np.zeros((ck.N_PARAM, n_plat, n_car))
    for b in range(n_plat):
        for i, p in enumerate(cars):
            state[:, b, i] = ck.car_rest_state(p, x_m=100.0 - 12.0 * i, v_mps=[0.0, 5.0, 20.0][i])
            params[:, b, i] = ck.car_param_vector(p)
    n = 20001
    road = np.zeros((2, n, ck.N_TABLE))
    road[:, :, ck.T_COS] = 1.0
    road[0, :, ck.T_Z] = 0.01 * np.sin(np.arange(n) * 0.3)
    road[1, :, ck.T_SIN] = 0.03
    road[1, :, ck.T_COS] = np.sqrt(1.0 - 0.03**2)
    dx = np.array([0.05, 0.05])
    road_index = np.array([0, 1])
    drive = np.array([[1500.0, 0.0, 400.0], [0.0, 0.0, 2000.0]])
    brake = np.array([[0.0, 3000.0, 0.0], [500.0, 0.0, 0.0]])
    return state, params, road, dx, road_index, drive, brake


def test_kernel_matches_reference_over_1000_substeps():
    state, params, road, dx, ri, drive, brake = _scenario()
    s_kernel, s_ref = state.copy(), state.copy()
    n = 1000
    recs = np.zeros((2, 3, n, ck.N_REC))
    status = np.zeros(2, dtype=np.int64)
    written = ck.advance_car_platoons(s_kernel, params, road, dx, ri, drive, brake, n, 1e-4, 1, 0, recs, status)
    recs_ref = reference_advance(s_ref, params, road, dx, ri, drive, brake, n, 1e-4, 1)
    assert written == n
    assert np.all(status == 0)
    d_state, state_name, d_rec, rec_name = _relative_differences(s_kernel, s_ref, recs, recs_ref)
    assert d_state < 1e-9, state_name
    assert d_rec < 1e-9, rec_name
    # the scenario really exercised what it claims: a launch, a braking car, a car on the grade
    assert s_ref[ck.S_VX, 0, 0] > 0.1 and s_ref[ck.S_VX, 0, 1] < 5.0
    assert np.abs(recs_ref[..., ck.R_FX_F]).max() > 1000.0
    # ... and the slip controllers: traction control on the launch, anti-lock on the braking car
    assert recs_ref[0, 0, :, ck.R_SLIP_CONTROL_F].min() < 0.95
    assert recs_ref[0, 1, :, ck.R_SLIP_CONTROL_R].min() < 0.95


def _relative_differences(s_a, s_b, recs_a, recs_b):
    """Largest state difference relative to the state (floor 1 mm, 1 mm/s, 1 mrad) and largest
    record difference relative to the channel's peak over the run, with their names."""
    rel_state = np.abs(s_a - s_b) / np.maximum(np.abs(s_b), 1e-3)
    peak = np.maximum(np.abs(recs_b).max(axis=2, keepdims=True), 1e-6)
    rel_rec = np.abs(recs_a - recs_b) / peak
    return (
        rel_state.max(),
        ck.STATE_NAMES[np.unravel_index(rel_state.argmax(), rel_state.shape)[0]],
        rel_rec.max(),
        ck.RECORD_NAMES[np.unravel_index(rel_rec.argmax(), rel_rec.shape)[3]],
    )


def test_polynomial_functions_change_a_trajectory_by_less_than_1e_minus_6():
    """The tyre law's polynomials against NumPy's exact functions, over the same 1,000 substeps:
    the difference a user of the kernel sees (measured 2.3e-7 in the states, 3.2e-7 in the
    records, the rear slip)."""
    state, params, road, dx, ri, drive, brake = _scenario()
    s_poly, s_exact = state.copy(), state.copy()
    r_poly = reference_advance(s_poly, params, road, dx, ri, drive, brake, 1000, 1e-4, 1)
    r_exact = reference_advance(s_exact, params, road, dx, ri, drive, brake, 1000, 1e-4, 1, elementary="exact")
    d_state, state_name, d_rec, rec_name = _relative_differences(s_poly, s_exact, r_poly, r_exact)
    assert d_state < 1e-6, state_name
    assert d_rec < 1e-6, rec_name
    # and they do differ: the reference really switched functions
    assert d_rec > 1e-9


def test_reference_rejects_unknown_elementary_functions():
    state, params, road, dx, ri, drive, brake = _scenario()
    with pytest.raises(ValueError, match="elementary"):
        reference_advance(state, params, road, dx, ri, drive, brake, 1, 1e-4, elementary="libm")


def test_record_phase_spans_calls():
    """Records every 7 substeps land at the same instants whether the run is split or not."""
    state, params, road, dx, ri, drive, brake = _scenario()
    s_one, s_split = state.copy(), state.copy()
    status = np.zeros(2, dtype=np.int64)
    r_one = np.zeros((2, 3, 10, ck.N_REC))
    assert ck.advance_car_platoons(s_one, params, road, dx, ri, drive, brake, 70, 1e-4, 7, 0, r_one, status) == 10
    r_a = np.zeros((2, 3, 10, ck.N_REC))
    r_b = np.zeros((2, 3, 10, ck.N_REC))
    na = ck.advance_car_platoons(s_split, params, road, dx, ri, drive, brake, 30, 1e-4, 7, 0, r_a, status)
    nb = ck.advance_car_platoons(s_split, params, road, dx, ri, drive, brake, 40, 1e-4, 7, 30 % 7, r_b, status)
    assert (na, nb) == (4, 6)
    np.testing.assert_array_equal(np.concatenate([r_a[:, :, :na], r_b[:, :, :nb]], axis=2), r_one)
    np.testing.assert_array_equal(s_split, s_one)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_torque_flags_the_platoon_and_freezes_it(bad):
    state, params, road, dx, ri, drive, brake = _scenario()
    drive[1, 2] = bad
    before = state.copy()
    status = np.zeros(2, dtype=np.int64)
    recs = np.zeros((2, 3, 10, ck.N_REC))
    ck.advance_car_platoons(state, params, road, dx, ri, drive, brake, 100, 1e-4, 10, 0, recs, status)
    assert status[1] == ck.STATUS_INPUT and status[0] == ck.STATUS_OK
    np.testing.assert_array_equal(state[:, 1], before[:, 1])
    assert np.all(np.isfinite(state))
