"""Policies by name (``agents.resolve.make_policy``)."""

import importlib.util

import pytest

from agents import ACCPolicy, AdaptiveLawPolicy, PathCACCPolicy, PloegCACCPolicy, RandomPolicy
from agents.resolve import PolicySpecError, list_pretrained, make_policy
from platoon_env import car_platoon_v0
from platoon_env._validation import ParameterError


def test_baselines_by_name():
    env = car_platoon_v0.parallel_env(n_followers=2, topology="PLF")
    for name, cls in [
        ("adaptive", AdaptiveLawPolicy),
        ("acc", ACCPolicy),
        ("path", PathCACCPolicy),
        ("ploeg", PloegCACCPolicy),
        ("random", RandomPolicy),
    ]:
        assert type(make_policy(name, env)) is cls
    # a baseline that cannot run on the configuration says why
    with pytest.raises(ParameterError, match="must receive from the leader"):
        make_policy("path", car_platoon_v0.parallel_env(n_followers=2, topology="PF"))


def test_unknown_specs_are_clear_errors(tmp_path):
    env = car_platoon_v0.parallel_env(n_followers=2)
    with pytest.raises(PolicySpecError, match="neither a baseline .*adaptive, acc, path, ploeg, random"):
        make_policy("adaptve", env)
    with pytest.raises(PolicySpecError, match="no pretrained policy 'nonesuch'; available:"):
        make_policy("pretrained:nonesuch", env)
    assert "nonesuch" not in list_pretrained()
    model = tmp_path / "model.zip"
    model.write_bytes(b"not a model")
    if importlib.util.find_spec("agents.trained") is None:
        with pytest.raises(PolicySpecError, match="load_trained_policy is not available"):
            make_policy(str(model), env)
    else:  # the loader is installed: a file that is no model must not load silently
        with pytest.raises(Exception):  # noqa: B017  (whatever SB3's loader raises for a non-model file)
            make_policy(str(model), env)
