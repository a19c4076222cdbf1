"""The batched vector env equals B single envs; make_vec in every mode."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import platoon_env  # noqa: F401  (registers the ids)
from platoon_env.envs import CarPlatoonVectorEnv

KW = dict(n_followers=2, episode_length_s=1.0)  # 10 steps: the rollout crosses an autoreset


def _singles_next_step(env_id, n_envs, seed, actions, **kw):
    """B single envs driven with Gymnasium's NEXT_STEP autoreset semantics."""
    envs = [gym.make(env_id, **kw).unwrapped for _ in range(n_envs)]
    obs = [e.reset(seed=seed + i)[0] for i, e in enumerate(envs)]
    done = [False] * n_envs
    out = [np.array(obs)]
    rews, terms, truncs = [], [], []
    for act in actions:
        o_row, r_row, te_row, tr_row = [], [], [], []
        for i, e in enumerate(envs):
            if done[i]:
                o, _ = e.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, _ = e.step(act[i])
            done[i] = te or tr
            o_row.append(o), r_row.append(r), te_row.append(te), tr_row.append(tr)
        out.append(np.array(o_row)), rews.append(r_row), terms.append(te_row), truncs.append(tr_row)
    return np.array(out), np.array(rews), np.array(terms), np.array(truncs)


@pytest.mark.parametrize(
    "env_id", ["platoon_env/CarPlatoon-v0", "platoon_env/CarPlatoonSingleFollower-v0", "platoon_env/TrainPlatoon-v0"]
)
def test_vector_env_equals_single_envs(env_id):
    n_envs, seed, n_steps = 3, 21, 14 if "Train" not in env_id else 12
    vec = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **KW)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert vec.num_envs == n_envs
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (n_steps,) + vec.action_space.shape).astype(np.float32)
    obs, _ = vec.reset(seed=seed)
    got_obs, got_r, got_te, got_tr = [obs], [], [], []
    for act in actions:
        obs, r, te, tr, info = vec.step(act)
        got_obs.append(obs), got_r.append(r), got_te.append(te), got_tr.append(tr)
        assert info["spacing_error_m"].shape == (n_envs, KW["n_followers"])
    ref_obs, ref_r, ref_te, ref_tr = _singles_next_step(env_id, n_envs, seed, actions, **KW)
    np.testing.assert_allclose(np.array(got_obs), ref_obs, rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.array(got_r), ref_r, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(np.array(got_te), ref_te)
    np.testing.assert_array_equal(np.array(got_tr), ref_tr)
    assert np.array(got_tr).any()  # the autoreset was exercised
    vec.close()


def test_vector_spaces_and_sync_mode():
    vec = gym.make_vec("platoon_env/CarPlatoon-v0", num_envs=2, **KW)
    assert isinstance(vec.unwrapped, CarPlatoonVectorEnv)
    single = gym.make("platoon_env/CarPlatoon-v0", **KW)
    assert vec.single_observation_space == single.observation_space
    assert vec.single_action_space == single.action_space
    assert vec.observation_space.shape == (2,) + single.observation_space.shape
    sync = gym.make_vec("platoon_env/CarPlatoon-v0", num_envs=2, vectorization_mode="sync", **KW)
    o1, _ = vec.reset(seed=4)
    o2, _ = sync.reset(seed=4)
    np.testing.assert_allclose(o1, o2, atol=1e-6)
    a = np.full((2, 2), 0.5, np.float32)
    np.testing.assert_allclose(vec.step(a)[0], sync.step(a)[0], atol=1e-6)
    sync.close()


def test_async_mode_runs():
    vec = gym.make_vec("platoon_env/CarPlatoonSingleFollower-v0", num_envs=2, vectorization_mode="async", **KW)
    obs, _ = vec.reset(seed=0)
    for _ in range(3):
        obs, r, te, tr, _ = vec.step(vec.action_space.sample())
    assert obs.shape == (2,) + vec.single_observation_space.shape and np.isfinite(r).all()
    vec.close()


def test_reset_mask_and_nan_in_vector():
    vec = CarPlatoonVectorEnv(3, **KW)
    obs, _ = vec.reset(seed=1)
    for _ in range(3):
        vec.step(np.zeros((3, 2), np.float32))
    before = vec.core.obs.copy()
    obs, _ = vec.reset(options={"reset_mask": np.array([False, True, False])})
    assert np.array_equal(vec.core.obs[0], before[0]) and not np.array_equal(vec.core.obs[1], before[1])
    bad = np.zeros((3, 2), np.float32)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="sub-environment 2.*follower_2"):
        vec.step(bad)
