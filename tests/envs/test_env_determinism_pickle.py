"""Seeded determinism, randomisation switches and pickling."""

import pickle

import numpy as np

from platoon_env import car_platoon_v0, train_platoon_v0


def _rollout(env, seed, n):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(7)
    out = [np.concatenate([obs[a] for a in env.possible_agents])]
    rewards = []
    for _ in range(n):
        acts = {a: rng.uniform(-1, 1, 1).astype(np.float32) for a in env.agents}
        obs, r, te, tr, _ = env.step(acts)
        out.append(np.concatenate([obs[a] for a in env.possible_agents]))
        rewards.append([r[a] for a in env.possible_agents])
        if not env.agents:
            break
    return np.array(out), np.array(rewards)


def test_same_seed_same_episode_different_seed_differs():
    kw = dict(n_followers=3, episode_length_s=3.0)
    o1, r1 = _rollout(car_platoon_v0.parallel_env(**kw), 11, 20)
    o2, r2 = _rollout(car_platoon_v0.parallel_env(**kw), 11, 20)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    o3, _ = _rollout(car_platoon_v0.parallel_env(**kw), 12, 20)
    assert not np.array_equal(o1, o3)


def test_randomisation_switches():
    kw = dict(n_followers=2, episode_length_s=1.0)
    env = car_platoon_v0.parallel_env(**kw)
    setups = []
    for seed in (1, 2):
        env.reset(seed=seed)
        setups.append(dict(env.core.episode[0]))
    assert setups[0]["start_m"] != setups[1]["start_m"]
    env = car_platoon_v0.parallel_env(randomize=False, **kw)
    fixed = []
    for seed in (1, 2):
        env.reset(seed=seed)
        fixed.append(dict(env.core.episode[0]))
    assert fixed[0] == fixed[1]
    assert fixed[0]["initial_speed_mps"] == 0.0 and fixed[0]["friction"] == "dry"
    assert fixed[0]["mass_factor"] == [1.0, 1.0, 1.0]
    # one switch off: the start is fixed, the rest still varies
    env = car_platoon_v0.parallel_env(randomize_start=False, **kw)
    env.reset(seed=1)
    a = dict(env.core.episode[0])
    env.reset(seed=2)
    b = dict(env.core.episode[0])
    assert a["start_m"] == b["start_m"] and a["mass_factor"] != b["mass_factor"]


def test_pickle_round_trip_mid_episode():
    for mod, kw in (
        (car_platoon_v0, dict(n_followers=2, episode_length_s=3.0, delay_s=0.05)),
        (train_platoon_v0, dict(n_followers=1, episode_length_s=1.0)),
    ):
        env = mod.parallel_env(**kw)
        env.reset(seed=5)
        for _ in range(3):
            env.step({a: np.array([0.3], np.float32) for a in env.agents})
        clone = pickle.loads(pickle.dumps(env))
        for _ in range(5):
            acts = {a: np.array([-0.2], np.float32) for a in env.agents}
            o1, r1, *_ = env.step(acts)
            o2, r2, *_ = clone.step(acts)
            for a in o1:
                np.testing.assert_array_equal(o1[a], o2[a])
                assert r1[a] == r2[a]


def test_unpickled_env_reports_the_reward_terms_it_computes():
    # NumPy views come back from a pickle as copies: a view of the compiled call's terms block
    # kept as an attribute went stale in the copy (core.terms, the reset's clearing)
    env = car_platoon_v0.parallel_env(n_followers=2, episode_length_s=3.0)
    env.reset(seed=2)
    zero = {a: np.zeros(1, np.float32) for a in env.possible_agents}
    for _ in range(3):
        env.step(zero)
    copy = pickle.loads(pickle.dumps(env))
    for _ in range(2):
        _, _, _, _, infos = copy.step(zero)
    for i, agent in enumerate(copy.possible_agents):
        for key, value in infos[agent]["reward_terms"].items():
            assert copy.core.terms[key][0, i] == -value
    _, infos = copy.reset(seed=3)
    assert not any(v.any() for v in copy.core.terms.values())
    assert all(v == 0.0 for info in infos.values() for v in info["reward_terms"].values())


def test_wet_surface_reaches_the_tyre_and_rail_parameters():
    from platoon_env.dynamics import car_kernel as ck
    from platoon_env.dynamics import rail_kernel as rk

    dry = car_platoon_v0.parallel_env(n_followers=1, randomize=False, episode_length_s=1.0)
    wet = car_platoon_v0.parallel_env(n_followers=1, randomize=False, friction="wet", episode_length_s=1.0)
    dry.reset(seed=0), wet.reset(seed=0)
    k = ck._PARAM_NAMES.index("lam_mu")
    assert wet.core.episode[0]["friction"] == "wet"
    np.testing.assert_allclose(wet.core.plant.sim.params[k], 0.82 * dry.core.plant.sim.params[k])
    tw = train_platoon_v0.parallel_env(n_followers=1, randomize=False, friction="wet", episode_length_s=1.0)
    td = train_platoon_v0.parallel_env(n_followers=1, randomize=False, episode_length_s=1.0)
    tw.reset(seed=0), td.reset(seed=0)
    j = rk._PARAM_NAMES.index("mu0")
    assert tw.core.plant.sim.rail == ["wet"]
    assert (tw.core.plant.sim.params[j] < td.core.plant.sim.params[j]).all()
