"""CarParams.with_mass: the fast copy a reset makes per car equals dataclasses.replace and keeps
the checks the mass takes part in."""

import dataclasses

import pytest

from platoon_env._validation import ParameterError
from platoon_env.dynamics import car_kernel as ck
from platoon_env.dynamics.car_params import CarParams


def test_with_mass_equals_dataclasses_replace_and_derives_from_the_new_mass():
    base = CarParams()
    wet = dataclasses.replace(base.tyre, friction_scale=0.6)
    for mass in (1200.0, base.mass_kg * 1.37):
        fast, ref = base.with_mass(mass, tyre=wet), dataclasses.replace(base, mass_kg=mass, tyre=wet)
        assert fast == ref and hash(fast) == hash(ref)
        assert (ck.car_param_vector(fast) == ck.car_param_vector(ref)).all()
        assert fast.stability_step_bound_s() == ref.stability_step_bound_s()
        assert fast.sprung_mass_kg == mass - base.unsprung_mass_front_kg - base.unsprung_mass_rear_kg
    assert base.with_mass(1300.0).tyre is base.tyre  # the tyre kept unless given
    assert base.mass_kg == CarParams().mass_kg  # the original untouched
    with pytest.raises(dataclasses.FrozenInstanceError):
        base.with_mass(1300.0).mass_kg = 1.0


def test_with_mass_refuses_what_dataclasses_replace_refuses():
    base = CarParams()
    with pytest.raises(ParameterError, match=r"mass_kg = 100 kg is outside the allowed range \[300, 40000\]"):
        base.with_mass(100.0)
    # unsprung masses of 2 x 160 kg must stay below half of the mass (600 kg: they are not)
    light = dataclasses.replace(base, unsprung_mass_front_kg=160.0, unsprung_mass_rear_kg=160.0)
    with pytest.raises(ParameterError, match="below half of mass_kg"):
        dataclasses.replace(light, mass_kg=600.0)
    with pytest.raises(ParameterError, match="below half of mass_kg"):
        light.with_mass(600.0)
    with pytest.raises(ParameterError, match="tyre must be a MagicFormulaParams"):
        base.with_mass(1300.0, tyre="wet")
