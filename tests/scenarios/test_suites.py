"""Scenario suites: the stable names, valid configurations, and splits that do not leak."""

import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.envs.config import CarPlatoonConfig, TrainPlatoonConfig
from platoon_env.route import default_metro_line, default_road, load_route
from platoon_env.scenarios import EMERGENCY_FIELD, HELD_OUT_ROUTES, SPLITS, SUITES, get_suite, route_path

REPO = Path(__file__).resolve().parents[2]
KINDS = ("nominal", "actuator", "v2v", "errors", "mismatch", "emergency", "join-leave")


def test_the_cited_names_exist():
    assert set(SUITES) == {f"{fam}-{k}" for fam in ("car", "train") for k in KINDS}
    with pytest.raises(ParameterError, match="unknown suite 'car-foo'; allowed: car-nominal"):
        get_suite("car-foo")
    with pytest.raises(ParameterError, match="split = 'test'"):
        get_suite("car-nominal").scenarios("test")


def test_splits_are_disjoint():
    """No seed, route or scenario name of the held-out split is in train or validation."""
    for suite in SUITES.values():
        by_split = {sp: suite.scenarios(sp) for sp in SPLITS}
        seeds = {sp: set().union(*(set(s.seeds) for s in sc)) for sp, sc in by_split.items()}
        routes = {sp: {s.route for s in sc} for sp, sc in by_split.items()}
        names = [s.name for sc in by_split.values() for s in sc]
        assert len(names) == len(set(names))
        for a in SPLITS:
            assert seeds[a] and routes[a]
            for b in SPLITS:
                if a < b:
                    assert not seeds[a] & seeds[b], (suite.name, a, b)
        assert not routes["held-out"] & (routes["train"] | routes["validation"])
        assert routes["held-out"] == set(HELD_OUT_ROUTES[suite.family])
        # the same conditions on every split: only routes and seeds differ
        conds = {sp: [(s.condition, s.config) for s in sc] for sp, sc in by_split.items()}
        assert {c for c, _ in conds["train"]} == {c for c, _ in conds["held-out"]}


def test_held_out_routes_are_other_routes_and_regenerate_identically():
    builtin = {"car": default_road(), "train": default_metro_line()}
    for family, names in HELD_OUT_ROUTES.items():
        for name in names:
            r = load_route(route_path(name))
            assert r.kind == builtin[family].kind
            assert r.name != builtin[family].name
            assert r.irregularity.seed != builtin[family].irregularity.seed
            assert not np.array_equal(r.speed_limit_mps, builtin[family].speed_limit_mps)
            assert route_path(name).stat().st_size < 100_000
    spec = importlib.util.spec_from_file_location("make_heldout_routes", REPO / "bench" / "make_heldout_routes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main(["--check"]) == 0


def test_every_condition_is_a_valid_env_configuration():
    for suite in SUITES.values():
        cls = CarPlatoonConfig if suite.family == "car" else TrainPlatoonConfig
        for sc in suite.scenarios("train"):
            if sc.missing_fields():
                continue  # tested below
            cfg = cls.from_kwargs(**sc.env_kwargs())
            for k, v in sc.config.items():
                assert getattr(cfg, k) == v, (sc.name, k)


def test_emergency_suites_need_the_leader_braking_field():
    sc = get_suite("car-emergency").scenarios("held-out")[0]
    names = {f.name for f in dataclasses.fields(CarPlatoonConfig)}
    if EMERGENCY_FIELD not in names:
        assert sc.missing_fields() == (EMERGENCY_FIELD,)
        pytest.skip(f"the env config has no {EMERGENCY_FIELD!r} yet (leader emergency braking, issue 10)")
    assert sc.missing_fields() == ()
    env = sc.make_env(episode_length_s=25.0)
    env.reset(seed=sc.seeds[0])


@pytest.mark.parametrize("family", ["car", "train"])
def test_a_held_out_scenario_runs_on_its_route(family):
    sc = get_suite(f"{family}-v2v").scenarios("held-out")[-1]
    env = sc.make_env(episode_length_s=1.0)
    assert env.core.route.name == load_route(route_path(sc.route)).name
    assert env.config.delay_s == 0.3 and env.config.packet_loss == 0.3 and not env.config.randomize_delay
    obs, _ = env.reset(seed=sc.seeds[0])
    while env.agents:
        obs, *_ = env.step({a: np.zeros(1, dtype=np.float32) for a in env.agents})
    moved = sc.on_route(
        str(
            REPO
            / "platoon_env"
            / "route"
            / "data"
            / ("default_road.json" if family == "car" else "default_metro_line.json")
        )
    )
    assert moved.name.endswith("@default_road" if family == "car" else "@default_metro_line")
    assert moved.make_env(episode_length_s=1.0).core.route.name != env.core.route.name
