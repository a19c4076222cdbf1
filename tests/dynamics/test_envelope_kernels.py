"""The compiled traction/brake envelopes and the train blending against the NumPy code they replaced.

The oracles are the array implementations before they became kernels (kept here as the
reference): ``CarParams.traction_limit_n`` / ``max_brake_force_n``, ``TractionEnvelope.force_n``
and ``distribute_train_force_arrays``.
"""

import math

import numpy as np
import pytest
from numba import njit

from platoon_env.dynamics import CarParams
from platoon_env.dynamics.car_params import car_envelope_kernel
from platoon_env.dynamics.rail_params import (
    METRO_DYNAMIC_BRAKE,
    METRO_TRACTION,
    TractionEnvelope,
    TrainParams,
    distribute_train_force_arrays,
    distribute_train_force_kernel,
)

EV = CarParams(max_regen_brake_force_n=6000.0, max_regen_brake_power_w=60e3)


def _car_traction_oracle(p, v):
    return np.minimum(p.max_drive_force_n, p.max_drive_power_w / np.maximum(np.abs(v), 1e-3))


def _car_brake_oracle(p, v):
    v = np.maximum(np.abs(np.asarray(v, dtype=float)), 1e-3)
    regen = (
        np.minimum(p.max_regen_brake_force_n, p.max_regen_brake_power_w / v) if p.max_regen_brake_force_n > 0 else 0.0
    )
    return p.max_friction_brake_force_n + regen


def _envelope_oracle(e, speed):
    v = np.abs(np.asarray(speed, dtype=float))
    f = np.where(
        v <= e.base_speed_mps, e.max_force_n, e.max_force_n * e.base_speed_mps / np.maximum(v, e.base_speed_mps)
    )
    if e.fade_speed_mps > 0.0:
        f = np.where(v < e.fade_speed_mps, f * v / e.fade_speed_mps, f)
    return np.where(v > e.cutoff_speed_mps, 0.0, f)


def _distribute_oracle(train, demand_n, speed_mps, carriage_mass_kg=None):
    d, v = np.broadcast_arrays(np.asarray(demand_n, dtype=float), np.asarray(speed_mps, dtype=float))
    motors = np.array([c == "M" for c in train.layout])
    n, n_m = train.n_carriages, max(train.n_motor, 1)
    traction_side = d >= 0.0
    per_motor_t = np.minimum(d / n_m, _envelope_oracle(train.traction, v))
    need = -d
    per_motor_b = np.minimum(need / n_m, _envelope_oracle(train.dynamic_brake, v))
    has_motor = train.n_motor > 0
    traction = np.where((traction_side[..., None] & motors) & has_motor, per_motor_t[..., None], 0.0)
    dynamic = np.where((~traction_side[..., None] & motors) & has_motor, per_motor_b[..., None], 0.0)
    rest = need - dynamic.sum(axis=-1)
    mass = train.carriage.mass_kg if carriage_mass_kg is None else np.asarray(carriage_mass_kg, dtype=float)
    cap = train.friction_brake_max_decel_mps2 * mass
    per_fb = np.where(~traction_side & (rest > 0.0), np.minimum(rest / n, cap), 0.0)
    return traction, dynamic, np.broadcast_to(per_fb[..., None], traction.shape)


SPEEDS = np.concatenate(
    [[0.0, 1e-4, -3.0, 2.0, 8.0 / 3.6, 38.0 / 3.6, 40.0 / 3.6, 82.0 / 3.6, 30.0], np.linspace(0, 35, 41)]
)


@pytest.mark.parametrize("p", [CarParams(), EV], ids=["friction only", "with regen"])
def test_car_envelopes_equal_the_numpy_formulas(p):
    for v in (SPEEDS, SPEEDS.reshape(2, -1)):
        np.testing.assert_allclose(p.traction_limit_n(v), _car_traction_oracle(p, v), rtol=1e-15)
        np.testing.assert_allclose(
            p.max_brake_force_n(v), np.broadcast_to(_car_brake_oracle(p, v), v.shape), rtol=1e-15
        )
    assert isinstance(p.traction_limit_n(10.0), float) and p.traction_limit_n(40.0) == p.max_drive_power_w / 40.0
    assert p.max_brake_force_n(0.0) == p.max_friction_brake_force_n + min(p.max_regen_brake_force_n, 6e7)


def test_car_envelope_kernel_caps_traction_by_adhesion_and_masks():
    v = SPEEDS.reshape(2, -1)
    adhesion = np.full_like(v, 5000.0)
    adhesion[1] = np.inf
    traction, brake = np.full_like(v, -1.0), np.full_like(v, -1.0)
    active = np.array([True, True])
    car_envelope_kernel(v, adhesion, active, *EV.envelope_kernel_args(), traction, brake)
    np.testing.assert_array_equal(traction, np.minimum(_car_traction_oracle(EV, v), adhesion))
    np.testing.assert_array_equal(brake, _car_brake_oracle(EV, v))
    traction[:], v[1, 0] = -1.0, np.nan
    car_envelope_kernel(v, adhesion, np.array([False, True]), *EV.envelope_kernel_args(), traction, brake)
    assert (traction[0] == -1.0).all() and np.isnan(traction[1, 0]) and np.isfinite(traction[1, 1:]).all()


@pytest.mark.parametrize(
    "envelope",
    [METRO_TRACTION, METRO_DYNAMIC_BRAKE, TractionEnvelope(50e3, 5.0, math.inf, 0.0)],
    ids=["traction", "dynamic brake", "no cut-off"],
)
def test_traction_envelope_equals_the_numpy_formula(envelope):
    np.testing.assert_allclose(envelope.force_n(SPEEDS), _envelope_oracle(envelope, SPEEDS), rtol=1e-15)
    assert envelope.force_n(3.0) == float(_envelope_oracle(envelope, 3.0))
    assert np.isnan(envelope.force_n(np.nan))


@pytest.mark.parametrize("layout", ["TMMMMT", "MTTM", "TTT", "MMMMTTTTMMMM"])
def test_train_blending_equals_the_numpy_implementation(layout):
    train = TrainParams(layout=layout)
    rng = np.random.default_rng(len(layout))
    demand = rng.uniform(-2.5e6, 0.6e6, (8, 3))
    demand[0, 0] = 0.0
    speed = rng.uniform(0.0, 25.0, (8, 3))
    speed[1] = [0.0, 1.0, 30.0]  # the dynamic brake's fade, the traction cut-off
    mass = rng.uniform(50e3, 60e3, (8, 3))
    for m in (None, mass):
        got = distribute_train_force_arrays(train, demand, speed, m)
        want = _distribute_oracle(train, demand, speed, m)
        for g, w in zip(got, want, strict=True):
            assert g.shape == (8, 3, train.n_carriages)
            np.testing.assert_allclose(g, w, rtol=1e-13, atol=1e-6)
    # scalar and 1-D inputs keep their shapes
    assert distribute_train_force_arrays(train, -1e5, 10.0)[2].shape == (train.n_carriages,)


def test_train_blending_kernel_masks_and_keeps_nan_in_its_train():
    train = TrainParams()
    demand = np.array([[-3e5, np.nan], [2e5, -3e5]])
    speed = np.full((2, 2), 10.0)
    mass = np.full((2, 2), 53.3e3)
    outs = np.full((3, 2, 2, 6), -1.0)
    distribute_train_force_kernel(
        demand, speed, mass, np.array([True, False]), *train.distribution_kernel_args(), *outs
    )
    assert np.isnan(outs[1, 0, 1, 1:5]).all() and np.isfinite(outs[:, 0, 0]).all()
    np.testing.assert_array_equal(outs[:, 1], -1.0)
    np.testing.assert_allclose(outs[1, 0, 0], [0, 75e3, 75e3, 75e3, 75e3, 0])  # 300 kN over 4 motors


@njit(cache=False)
def _fused_train_step(demand, speed, mass, active, args, outs):
    distribute_train_force_kernel(
        demand, speed, mass, active, args[0], args[1], args[2], args[3], args[4], args[5], args[6], args[7], args[8],
        args[9], outs[0], outs[1], outs[2],
    )  # fmt: skip
    return outs[0].sum() - outs[1].sum() - outs[2].sum()


def test_train_blending_kernel_composes_inside_another_compiled_function():
    train = TrainParams()
    demand, speed = np.array([[1e5, -4e5, -2e6]]), np.array([[5.0, 15.0, 1.0]])
    mass = np.full((1, 3), train.carriage.mass_kg)
    outs = np.zeros((3, 1, 3, 6))
    net = _fused_train_step(demand, speed, mass, np.ones(1, dtype=bool), train.distribution_kernel_args(), outs)
    want = _distribute_oracle(train, demand, speed)
    for g, w in zip(outs, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-13)
    assert net == pytest.approx(want[0].sum() - want[1].sum() - want[2].sum())
