"""Parameter-sharing vector envs (one slot per follower) equal the PettingZoo parallel env step for
step; SB3's VecEnv contract (terminal observations, TimeLimit.truncated, autoreset, VecNormalize);
the Gymnasium front's SAME_STEP autoreset; the PettingZoo -> SB3 path through SuperSuit."""

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from platoon_env import car_platoon_v0, train_platoon_v0
from platoon_env.envs import CarFollowerGymVectorEnv, CarFollowerVecEnv, TrainFollowerVecEnv

pytest.importorskip("stable_baselines3")
from stable_baselines3.common.vec_env import VecCheckNan, VecEnv, VecMonitor, VecNormalize  # noqa: E402

KW = dict(n_followers=3, episode_length_s=1.0)  # 10 steps: 15 steps cross an autoreset


def _parallel_rollout(make, seed, actions, n, **kw):
    """One parallel env driven with per-slot actions (n followers); reset (no seed) at each end.
    Returns per step: obs (n, D) after any reset, rewards, done, the obs before the reset."""
    env = make(**kw)
    o, _ = env.reset(seed=seed)
    first = np.array([o[a] for a in env.possible_agents])
    out = []
    for act in actions:
        o, r, te, tr, _ = env.step({a: act[i] for i, a in enumerate(env.possible_agents)})
        last = np.array([o[a] for a in env.possible_agents])
        rew = np.array([r[a] for a in env.possible_agents])
        done = te["follower_1"] or tr["follower_1"]
        trunc = tr["follower_1"] and not te["follower_1"]
        if done:
            o, _ = env.reset()
        out.append((np.array([o[a] for a in env.possible_agents]), rew, done, trunc, last))
    return first, out


@pytest.mark.parametrize("action_mode", ["absolute", "residual"])
def test_sb3_follower_vec_env_equals_the_parallel_env_step_for_step(action_mode):
    n_platoons, seed, n = 2, 5, KW["n_followers"]
    vec = CarFollowerVecEnv(n_platoons, seed=seed, action_mode=action_mode, **KW)
    assert isinstance(vec, VecEnv) and vec.num_envs == n_platoons * n
    assert vec.observation_space.shape == car_platoon_v0.parallel_env(**KW).observation_space("follower_1").shape
    actions = np.random.default_rng(1).uniform(-1, 1, (15, n_platoons * n, 1)).astype(np.float32)
    obs0 = vec.reset()
    steps = [vec.step(a) for a in actions]
    ends = 0
    for b in range(n_platoons):
        sl = slice(b * n, (b + 1) * n)
        first, ref = _parallel_rollout(
            car_platoon_v0.parallel_env, seed + b, actions[:, sl], n, action_mode=action_mode, **KW
        )
        np.testing.assert_array_equal(obs0[sl], first)
        for (obs, rew, dones, infos), (r_obs, r_rew, r_done, r_trunc, r_last) in zip(steps, ref, strict=True):
            np.testing.assert_array_equal(obs[sl], r_obs)
            np.testing.assert_allclose(rew[sl], r_rew.astype(np.float32), rtol=1e-6)
            assert (dones[sl] == r_done).all()
            for k, info in zip(range(sl.start, sl.stop), infos[sl], strict=True):
                assert info["platoon"] == b
                assert ("terminal_observation" in info) == r_done
                assert info["TimeLimit.truncated"] == r_trunc
                if r_done:
                    np.testing.assert_array_equal(info["terminal_observation"], r_last[k - sl.start])
            ends += r_done
    assert ends == n_platoons  # each platoon's episode ended once (step 10) and restarted


def test_train_follower_vec_env_equals_the_parallel_env():
    kw = dict(n_followers=2, episode_length_s=0.3)
    vec = TrainFollowerVecEnv(1, seed=3, **kw)
    actions = np.random.default_rng(2).uniform(-1, 1, (4, 2, 1)).astype(np.float32)
    obs0 = vec.reset()
    steps = [vec.step(a) for a in actions]
    first, ref = _parallel_rollout(train_platoon_v0.parallel_env, 3, actions, 2, **kw)
    np.testing.assert_array_equal(obs0, first)
    for (obs, rew, dones, infos), (r_obs, r_rew, r_done, _, r_last) in zip(steps, ref, strict=True):
        np.testing.assert_array_equal(obs, r_obs)
        np.testing.assert_allclose(rew, r_rew.astype(np.float32), rtol=1e-6)
        assert (dones == r_done).all()
        if r_done:
            np.testing.assert_array_equal(np.array([i["terminal_observation"] for i in infos]), r_last)
    assert steps[2][2].all()  # 0.3 s = 3 steps: the third ends the episode


def test_sb3_seed_attribute_calls_and_wrappers():
    vec = CarFollowerVecEnv(2, **KW)
    assert vec.seed(7) == [7, 7, 7, 8, 8, 8]
    a = vec.reset()
    assert vec.seed(7) and np.array_equal(vec.reset(), a)  # the same seed, the same start
    assert not np.array_equal(a[:3], a[3:])  # platoons draw their own scenarios
    assert vec.get_attr("n_followers") == [3] * 6 and vec.get_attr("n_followers", indices=[1]) == [3]
    assert vec.env_method("seed", 1) == [[1, 1, 1, 2, 2, 2]] * 6
    vec.set_attr("tag", "x")
    assert vec.get_attr("tag", indices=0) == ["x"]
    assert vec.env_is_wrapped(VecNormalize) == [False] * 6
    with pytest.raises(ValueError, match="slots"):
        vec.step(np.zeros((5, 1)))
    bad = np.zeros((6, 1))
    bad[4] = np.nan
    with pytest.raises(ValueError, match="platoon 1 .*follower_2"):
        vec.step(bad)
    # VecMonitor / VecNormalize / VecCheckNan stack on it; the monitor's episode return is the
    # sum of the slot's rewards over the episode
    env = VecNormalize(VecCheckNan(VecMonitor(CarFollowerVecEnv(1, seed=0, **KW)), raise_exception=True))
    env.reset()
    total = np.zeros(3)
    for _ in range(10):
        _, _, dones, infos = env.step(np.zeros((3, 1), np.float32))
        total += env.get_original_reward()
    assert dones.all()
    np.testing.assert_allclose([i["episode"]["r"] for i in infos], total, rtol=1e-5)
    assert np.isfinite(env.obs_rms.mean).all() and env.obs_rms.count > 10


def test_residual_action_zero_is_the_adaptive_law():
    """Residual action 0 drives every follower as the absolute env driven by the law's actions."""
    from agents import AdaptiveLawPolicy

    kw = dict(KW, episode_length_s=3.0, randomize=False, irregularity=None)
    res = car_platoon_v0.parallel_env(action_mode="residual", **kw)
    ab = car_platoon_v0.parallel_env(**kw)
    law = AdaptiveLawPolicy(ab)
    o_r, _ = res.reset(seed=0)
    o_a, _ = ab.reset(seed=0)
    law.reset(seed=0)
    zero = {a: np.zeros(1, np.float32) for a in res.possible_agents}
    while ab.agents:
        o_a, r_a, *_ = ab.step(law.act(o_a))
        o_r, r_r, *_ = res.step(zero)
        for a in ab.possible_agents:
            np.testing.assert_allclose(o_r[a], o_a[a], atol=1e-5)
    with pytest.raises(Exception, match="action_mode"):
        AdaptiveLawPolicy(res)


def test_gymnasium_follower_vector_env_same_step_autoreset():
    vec = CarFollowerGymVectorEnv(2, **KW)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP and vec.num_envs == 6
    sb3 = CarFollowerVecEnv(2, seed=11, **KW)
    obs, _ = vec.reset(seed=11)
    np.testing.assert_array_equal(obs, sb3.reset())
    actions = np.random.default_rng(3).uniform(-1, 1, (11, 6, 1)).astype(np.float32)
    for t, a in enumerate(actions):
        obs, rew, te, tr, infos = vec.step(a)
        s_obs, s_rew, s_done, s_infos = sb3.step(a)
        np.testing.assert_array_equal(obs, s_obs)
        assert ((te | tr) == s_done).all()
        assert infos["spacing_error_m"].shape == (6,)
        if t == 9:
            assert infos["_final_obs"].all()
            np.testing.assert_array_equal(
                np.stack(infos["final_obs"]), np.stack([i["terminal_observation"] for i in s_infos])
            )
        else:
            assert "final_obs" not in infos


def test_supersuit_pettingzoo_to_sb3_path():
    """The path for users who start from the parallel env: SuperSuit's Markov vector env."""
    ss = pytest.importorskip("supersuit")
    env = ss.pettingzoo_env_to_vec_env_v1(car_platoon_v0.parallel_env(**KW))
    venv = ss.concat_vec_envs_v1(env, 2, num_cpus=0, base_class="stable_baselines3")
    assert venv.num_envs == 2 * KW["n_followers"]
    # SuperSuit 3.11's SB3 wrapper has no working seed() (its ConcatVecEnv lacks it, so SB3's
    # model seed=... raises AttributeError): seed the concatenated envs' reset (copy i: seed + i)
    with pytest.raises(AttributeError, match="seed"):
        venv.seed(4)
    obs, _ = venv.venv.reset(seed=4)
    ours = CarFollowerVecEnv(1, seed=4, **KW).reset()
    np.testing.assert_array_equal(obs[:3], ours)  # the first platoon is the parallel env seeded 4
    for _ in range(10):
        obs, rew, dones, infos = venv.step(np.zeros((6, 1), np.float32))
    assert dones.all() and all("terminal_observation" in i for i in infos)
    venv.close()


def test_observed_law_action_is_the_law_of_the_observations_and_changes_nothing_else():
    """observe_law_action appends the law's demand (as the law run from the parallel env's
    observations computes it) and leaves the dynamics as they are."""
    from agents.trained import _LawFromObservations

    kw = dict(KW, action_mode="residual")
    seen = CarFollowerVecEnv(1, seed=6, observe_law_action=True, **kw)
    plain = CarFollowerVecEnv(1, seed=6, **kw)
    assert seen.observation_space.shape == (plain.observation_space.shape[0] + 1,)
    assert seen.observation_names[-1] == "law_action"
    par = car_platoon_v0.parallel_env(**kw)
    law = _LawFromObservations(par)
    o_par, _ = par.reset(seed=6)
    law.reset(6)
    o_seen, o_plain = seen.reset(), plain.reset()
    actions = np.random.default_rng(4).uniform(-1, 1, (12, 3, 1)).astype(np.float32)
    for a in actions:
        np.testing.assert_array_equal(o_seen[:, :-1], o_plain)
        expect = par.core.accel_to_action(law.accel(o_par))
        np.testing.assert_allclose(o_seen[:, -1], expect, atol=1e-6)
        o_seen, r_seen, d_seen, i_seen = seen.step(a)
        o_plain, r_plain, d_plain, _ = plain.step(a)
        np.testing.assert_array_equal(r_seen, r_plain)
        o_par, *_ = par.step({ag: a[i] for i, ag in enumerate(par.possible_agents)})
        if d_seen.any():
            assert i_seen[0]["terminal_observation"].shape == seen.observation_space.shape
            o_par, _ = par.reset()
            law.reset()


def test_follower_slots_outside_the_platoon_are_masked():
    """With joins and leaves every slot stays (an SB3 slot cannot leave): a follower outside
    the platoon gets a zero observation and reward 0, its action is ignored (its lane's speed
    loop drives it) and ``info["member"]`` is False; the members' slots equal the parallel env
    step for step."""
    n_platoons, seed, n = 2, 7, 3
    kw = dict(KW, membership_events=((0.3, "leave", 2), (0.6, "join", 3)))
    vec = CarFollowerVecEnv(n_platoons, seed=seed, **kw)
    actions = np.random.default_rng(2).uniform(-1, 1, (15, n_platoons * n, 1)).astype(np.float32)
    vec.reset()
    steps = [vec.step(a) for a in actions]
    for b in range(n_platoons):
        sl = slice(b * n, (b + 1) * n)
        env = car_platoon_v0.parallel_env(**kw)
        env.reset(seed=seed + b)
        for act, (obs, rew, dones, infos) in zip(actions, steps, strict=True):
            _, r, te, tr, _ = env.step({a: act[sl][env._index[a]] for a in env.agents})
            member = env.core.membership.member[0, 1:].copy()
            ref_obs, ref_rew = env.core.obs[0].copy(), env.core.rewards[0].copy()
            done = te.get("follower_1", False) or any(tr.values())
            if done:  # the slot's observation is the restarted platoon's
                env.reset()
            else:
                np.testing.assert_array_equal(obs[sl], ref_obs)
                assert not obs[sl][~member].any()
            assert [info["member"] for info in infos[sl]] == member.tolist()
            np.testing.assert_allclose(rew[sl], ref_rew.astype(np.float32), rtol=1e-6)
            assert (rew[sl][~member] == 0.0).all()
            assert (dones[sl] == done).all()
    assert not steps[2][0][1].any() and steps[2][3][1]["left_platoon"]  # follower_2 at 0.3 s
    assert steps[5][3][2]["joined_platoon"] and steps[5][0][2].any()  # follower_3 at 0.6 s
