"""Rail parameter sets: derived quantities, named validation errors and the explicit-step bound.

Every error must name the parameter set, the field, the value and the allowed range (or the
limiting mode), like the car's parameters do.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.dynamics import rail_kernel as rk
from platoon_env.dynamics.coupler import DraftGearParams
from platoon_env.dynamics.rail_params import (
    METRO_DYNAMIC_BRAKE,
    METRO_TRACTION,
    RailCarriageParams,
    TractionEnvelope,
    TrainParams,
    carriage_step_bound_s,
)
from platoon_env.dynamics.train_platoon import TrainPlatoonDynamics
from platoon_env.route import Route

TRACK = Route.uniform(2000.0, 25.0, kind="track", name="level")


# --------------------------------------------------------------------------- derived quantities


def test_default_carriage_is_the_papers_53_3_t_car():
    c = RailCarriageParams()
    assert c.mass_kg == pytest.approx(40.7e3 + 2 * 3.3e3 + 4 * 1.5e3) and c.mass_kg == pytest.approx(53.3e3)
    assert c.equivalent_mass_kg == pytest.approx(53.3e3 + 4 * 150.0 / 0.42**2)  # + 3.40 t of spinning wheelsets
    assert c.static_wheelset_load_n == pytest.approx(53.3e3 * 9.81 / 4)
    t = TrainParams()
    assert (t.n_carriages, t.n_motor, t.layout) == (6, 4, "TMMMMT")
    assert t.mass_kg == pytest.approx(6 * 53.3e3)
    # 1.0 m/s^2 at starting with a rotating-mass factor of 1.08, over four motor carriages
    assert METRO_TRACTION.max_force_n == pytest.approx(1.08 * 6 * 53.3e3 * 1.0 / 4, rel=1e-3)


def test_traction_envelope_constant_force_then_constant_power_then_cut_off():
    env = TractionEnvelope(max_force_n=100e3, base_speed_mps=10.0, cutoff_speed_mps=25.0)
    assert env.force_n(0.0) == env.force_n(10.0) == 100e3
    assert env.force_n(-5.0) == 100e3  # by speed magnitude
    assert env.force_n(20.0) == pytest.approx(50e3)  # P = 1 MW
    assert env.force_n(25.0) == pytest.approx(40e3) and env.force_n(25.01) == 0.0
    fading = TractionEnvelope(max_force_n=100e3, base_speed_mps=10.0, fade_speed_mps=2.0)
    assert fading.force_n(0.0) == 0.0 and fading.force_n(1.0) == pytest.approx(50e3) and fading.force_n(2.0) == 100e3
    assert METRO_DYNAMIC_BRAKE.force_n(0.0) == 0.0  # the dynamic brake cannot hold a train


# --------------------------------------------------------------------------- named errors


def test_draft_gear_slack_beyond_the_travel_is_a_named_error():
    """``slack_m`` is the TOTAL free play (half of it either side of the centre) and ``travel_m``
    the |deflection| at which the gear goes solid, slack included: the gear needs travel > slack/2.
    So a slack larger than the travel is refused once half of it reaches the travel."""
    with pytest.raises(
        ParameterError,
        match=r"DraftGearParams\.travel_m = 0\.02 m is outside the allowed range "
        r"\(slack_m/2, 0\.2\] = \(0\.025, 0\.2\] m: the travel must exceed half the slack",
    ):
        DraftGearParams(slack_m=0.05, travel_m=0.02)
    with pytest.raises(ParameterError, match=r"travel must exceed half the slack"):
        DraftGearParams(slack_m=0.04, travel_m=0.02)  # exactly at the limit: no gear left
    ok = DraftGearParams(slack_m=0.03, travel_m=0.02)  # 15 mm of free play either side, 5 mm of gear
    assert ok.effective_travel_m == pytest.approx(0.005)
    with pytest.raises(
        ParameterError, match=r"DraftGearParams\.slack_m = 0\.06 m is outside the allowed range \[0, 0\.05\] m"
    ):
        DraftGearParams(slack_m=0.06, travel_m=0.1)


def test_motor_layout_outside_the_consist_is_a_named_error():
    with pytest.raises(
        ParameterError,
        match=r"TrainParams motor index 7 is outside the consist of 6 carriages: "
        r"allowed range \[0, 5\]",
    ):
        TrainParams.with_motors(6, (0, 7))
    with pytest.raises(ParameterError, match=r"motor index -1 is outside"):
        TrainParams.with_motors(6, (-1,))
    with pytest.raises(ParameterError, match=r"TrainParams\.n_carriages = 0 must be >= 1"):
        TrainParams.with_motors(0, ())
    with pytest.raises(ParameterError, match=r"TrainParams\.layout = 'TMXT' must be 1 to 16 letters"):
        TrainParams(layout="TMXT")
    with pytest.raises(ParameterError, match=r"TrainParams\.layout = 'MMMMMMMMMMMMMMMMM' must be 1 to 16"):
        TrainParams(layout="M" * 17)
    assert TrainParams.with_motors(6, (0, 5)).layout == "MTTTTM"


def test_negative_or_inconsistent_envelope_is_a_named_error():
    with pytest.raises(
        ParameterError, match=r"TractionEnvelope\.max_force_n = -1 N is outside the allowed range \[0, inf\) N"
    ):
        TractionEnvelope(max_force_n=-1, base_speed_mps=10.0)
    with pytest.raises(
        ParameterError, match=r"TractionEnvelope\.base_speed_mps = 0 m/s is outside the allowed range \(0, inf\)"
    ):
        TractionEnvelope(max_force_n=1e3, base_speed_mps=0.0)
    with pytest.raises(
        ParameterError, match=r"TractionEnvelope\.cutoff_speed_mps = 5 m/s is outside the allowed range \[10, inf\)"
    ):
        TractionEnvelope(max_force_n=1e3, base_speed_mps=10.0, cutoff_speed_mps=5.0)
    with pytest.raises(
        ParameterError, match=r"TractionEnvelope\.fade_speed_mps = 12 m/s is outside the allowed range \[0, 10\]"
    ):
        TractionEnvelope(max_force_n=1e3, base_speed_mps=10.0, fade_speed_mps=12.0)
    with pytest.raises(ParameterError, match=r"TractionEnvelope\.max_force_n = nan"):
        TractionEnvelope(max_force_n=math.nan, base_speed_mps=10.0)


def test_unknown_rail_condition_is_a_named_error():
    with pytest.raises(
        ParameterError, match=r"TrainParams\.rail = 'mud' is not one of the allowed values \('dry', 'wet'\)"
    ):
        TrainParams(rail="mud")
    with pytest.raises(
        ParameterError, match=r"TrainPlatoonDynamics\.rail = 'mud' is not one of the allowed values \('dry', 'wet'\)"
    ):
        TrainPlatoonDynamics(n_trains=1, routes=TRACK, rail="mud")
    with pytest.raises(
        ParameterError, match=r"Route\.friction = 'mud' is not one of the allowed values \('dry', 'wet'\)"
    ):
        Route.uniform(100.0, 10.0, kind="track", friction="mud")


def test_a_road_surface_condition_is_not_silently_run_as_dry_rail():
    """A road-kind route may carry "snow" or "ice", which no Polach set describes. Handed to the
    train model it must be refused (a named error), not mapped to dry rail, the MOST adhesive
    condition. (At the time of writing ``TrainPlatoonDynamics.__init__`` maps every friction
    other than "wet" to "dry".)"""
    icy_road = Route.uniform(2000.0, 25.0, kind="road", friction="ice", name="icy")
    with pytest.raises(ParameterError, match=r"ice|road"):
        TrainPlatoonDynamics(n_trains=1, routes=icy_road)


def test_carriage_parameter_ranges_are_named():
    with pytest.raises(
        ParameterError, match=r"RailCarriageParams\.carbody_mass_kg = -1 is outside the allowed range \(0, inf\)"
    ):
        RailCarriageParams(carbody_mass_kg=-1.0)
    with pytest.raises(
        ParameterError, match=r"RailCarriageParams\.contact_damping_nspm = -5 is outside the allowed range \[0, inf\)"
    ):
        RailCarriageParams(contact_damping_nspm=-5.0)
    with pytest.raises(
        ParameterError,
        match=r"RailCarriageParams\.bogie_centre_spacing_m = 4 m is outside the allowed range \(4\.4, 19\) m",
    ):
        RailCarriageParams(bogie_centre_spacing_m=4.0)  # two 2.2 m bogies would overlap
    with pytest.raises(ParameterError, match=r"RailCarriageParams\.secondary_height_m = 2 m is outside"):
        RailCarriageParams(secondary_height_m=2.0)  # above the carbody's centre of gravity


# --------------------------------------------------------------------------- explicit-step bound


def _half_limit(k, c, m):
    """Half of the semi-implicit Euler limit 2 / (w (z + sqrt(z^2 + 1))) of a mode (k, c, m)."""
    w = math.sqrt(k / m)
    z = c / (2.0 * math.sqrt(k * m))
    return 1.0 / (w * (z + math.sqrt(z * z + 1.0)))


def test_step_bound_of_the_defaults_is_the_coupler_switch_and_is_derived_from_it():
    """Defaults: the draft gear's velocity switch acts as a damper of up to
    c + 0.75 (1 - eta) F_t / v_t = 3.2e7 N s/m between two carbodies (reduced mass m_c / 2), with
    the lock-up stiffness 80 MN/m: z = 12.5, and the bound is 0.63 ms."""
    c, g = RailCarriageParams(), DraftGearParams()
    bound, mode = carriage_step_bound_s(c, g)
    assert mode == "coupler lock-up"
    damping = g.damping_nspm + 0.75 * (1 - g.unloading_ratio) * g.force_at_travel_n / g.switch_velocity_mps
    assert damping == pytest.approx(3.2e7, rel=1e-3)
    assert bound == pytest.approx(_half_limit(g.lockup_stiffness_npm, damping, 0.5 * c.carbody_mass_kg), rel=1e-12)
    assert 5e-4 < bound < 8e-4
    # the wheelset on its contact spring, the next candidate, allows 3.8 ms
    contact = _half_limit(
        c.contact_stiffness_npm + c.primary_vertical_stiffness_npm,
        c.contact_damping_nspm + c.primary_vertical_damping_nspm,
        c.wheelset_mass_kg,
    )
    assert contact == pytest.approx(3.779e-3, rel=1e-3)
    soft = DraftGearParams(switch_velocity_mps=0.1)
    assert carriage_step_bound_s(c, soft) == (
        pytest.approx(contact, rel=1e-12),
        "wheelset vertical on the contact spring",
    )


def test_a_step_beyond_the_bound_is_refused_naming_the_limiting_mode():
    train = TrainParams()
    bound, _ = carriage_step_bound_s(train.carriage, train.coupler)
    with pytest.raises(
        ParameterError,
        match=r"dt_s = 0\.001 s is outside the allowed range \(0, 0\.000634\d*\] s: "
        r"the coupler lock-up mode of these train parameters limits the explicit step",
    ):
        TrainPlatoonDynamics(train, n_trains=1, routes=TRACK, dt_s=1e-3, record_interval_s=1e-2)
    soft = TrainParams(coupler=DraftGearParams(switch_velocity_mps=0.1))
    with pytest.raises(ParameterError, match=r"dt_s = 0\.005 s .*: the wheelset vertical on the contact spring mode"):
        TrainPlatoonDynamics(soft, n_trains=1, routes=TRACK, dt_s=5e-3, record_interval_s=1e-2)
    TrainPlatoonDynamics(
        train, n_trains=1, routes=TRACK, dt_s=bound, record_interval_s=10 * bound
    )  # at the bound: fine
    with pytest.raises(ParameterError, match=r"record_interval_s = 0\.00015 s must be a positive whole multiple"):
        TrainPlatoonDynamics(train, n_trains=1, routes=TRACK, dt_s=1e-4, record_interval_s=1.5e-4)


def test_the_bound_is_half_the_real_stability_limit_of_the_limiting_mode():
    """With the wheelset-on-contact mode limiting (soft coupler switch), a small vertical
    disturbance of the wheelsets decays at 1.9 x the bound (inside the true limit, 2 x) and
    grows until the wheel lifts off the rail at 2.1 x. The wrapper refuses such steps, so the
    kernel is called directly on the wrapper's arrays."""
    train = TrainParams(layout="T", coupler=DraftGearParams(switch_velocity_mps=0.1))
    bound, mode = carriage_step_bound_s(train.carriage, train.coupler)
    assert mode == "wheelset vertical on the contact spring"
    q_static = train.carriage.static_wheelset_load_n
    amplitude = {}
    for factor in (1.9, 2.1):
        h = factor * bound
        sim = TrainPlatoonDynamics(train, n_trains=1, routes=TRACK, dt_s=bound, record_interval_s=bound)
        sim.reset(x_m=[[100.0]])
        for q in range(4):
            sim.state[rk.S_WHEELSET + 5 * q + rk.W_Z] += 1e-5  # 10 um: 0.8 kN on the contact
        n = 1500
        records = np.zeros((1, 1, n, rk.N_REC))
        zeros = np.zeros((1, 1))
        rk.advance_train_platoons(
            sim.state,
            sim.params,
            sim.track,
            sim.track_dx,
            sim.track_index,
            sim.coupled,
            zeros,
            zeros,
            n,
            h,
            1,
            0,
            1,
            records,
            sim.status,
        )
        fz = records[0, 0, :, rk.R_FZ1]
        amplitude[factor] = (
            np.abs(fz[:100] - q_static).max(),
            np.abs(fz[-100:] - q_static).max(),
            fz.min(),
            sim.status[0],
        )
    first, last, lowest, status = amplitude[1.9]
    assert status == rk.STATUS_OK and lowest > 0.5 * q_static and last < 2.0 * first
    first, last, lowest, status = amplitude[2.1]
    assert lowest == 0.0 or status != rk.STATUS_OK  # the wheel left the rail (or the run blew up)


# --------------------------------------------------------------------------- inputs and failures


def test_bad_force_inputs_are_named_errors():
    sim = TrainPlatoonDynamics(n_trains=1, routes=TRACK)
    with pytest.raises(ValueError, match=r"traction_force_n\[0, 2\] = nan is not finite"):
        trac = np.zeros((1, 6))
        trac[0, 2] = np.nan
        sim.advance(trac, 0.0, 0.01)
    with pytest.raises(ValueError, match=r"brake_force_n\[0, 0\] = -1 N is negative; allowed range \[0, inf\)"):
        sim.advance(0.0, -1.0, 0.01)
    with pytest.raises(ParameterError, match=r"duration_s = 1e-05 s must be a positive whole multiple of dt_s"):
        sim.advance(0.0, 0.0, 1e-5)


def test_blow_up_ends_with_a_flag_not_silent_nans():
    sim = TrainPlatoonDynamics(TrainParams(layout="T"), n_trains=1, routes=TRACK)
    sim.reset(x_m=[[100.0]])
    sim.state[rk.S_WHEELSET + rk.W_Z] = -0.5  # a wheelset half a metre into the rail
    sim.advance(0.0, 0.0, 0.1)
    assert sim.status[0] != rk.STATUS_OK
    assert "blow-up" in sim.failure_message(0) or "beyond" in sim.failure_message(0)
