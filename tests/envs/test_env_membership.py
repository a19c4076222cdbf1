"""Followers joining and leaving mid-episode in the parallel env (config ``membership_events``):
the env equals the simulation driver with the same events step for step, PettingZoo's API holds
while ``agents`` changes, a leaver is no collision partner and is not scored."""

import h5py
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from platoon_env import car_platoon_v0
from platoon_env._validation import ParameterError
from platoon_env.control import Topology
from platoon_env.simulate import MembershipEvent, simulate_car_platoon

EVENTS = ((3.0, "leave", 2), (6.0, "join", 5))  # follower_2 leaves mid-platoon, follower_5 joins at the tail


def _env(**kw):
    base = dict(n_followers=5, topology="PF", randomize=False, episode_length_s=10.0, control_period_s=0.1)
    return car_platoon_v0.parallel_env(**{**base, **kw})


def test_env_with_a_leave_and_a_join_equals_the_driver(tmp_path):
    simulate_car_platoon(
        tmp_path,
        n_cars=6,
        topology="PF",
        duration_s=10.0,
        control_period_s=0.1,
        progress=False,
        events=[MembershipEvent(*e) for e in EVENTS],
    )
    with h5py.File(tmp_path / "records.h5") as f:
        want = np.array([f[f"platoon/spacing_error_{i + 1}_m"][()] for i in range(5)])[:, 9::10]
    # residual mode with action 0: the core's own adaptive law (float64 inputs, no observation round-off)
    env = _env(action_mode="residual", membership_events=EVENTS)
    env.reset(seed=0)
    got = []
    while env.agents:
        env.step({a: np.zeros(1, np.float32) for a in env.agents})
        got.append(env.core.spacing_error[0].copy())
    got = np.array(got).T
    assert got.shape == want.shape == (5, 100)
    # the env reports time t with the membership after t's events, the driver's record of t
    # belongs to the period before them: the two event instants differ, nothing else
    event_steps = [29, 59]
    keep = np.ones(100, dtype=bool)
    keep[event_steps] = False
    np.testing.assert_array_equal(np.isnan(got[:, keep]), np.isnan(want[:, keep]))
    np.testing.assert_allclose(got[:, keep], want[:, keep], rtol=0, atol=1e-9, equal_nan=True)
    # a non-trivial run: follower_3 closes the 12 m gap follower_2 left, follower_5 is out, then in
    assert got[2, 30] == pytest.approx(12.0, abs=0.5)
    assert np.isnan(got[1, 30:]).all() and np.isnan(got[4, :59]).all() and np.isfinite(got[4, 59:]).all()


def test_agents_change_and_the_parallel_api_holds():
    env = _env(membership_events=((1.0, "leave", 3), (2.0, "join", 5)), episode_length_s=4.0)
    obs, infos = env.reset(seed=1)
    assert env.agents == ["follower_1", "follower_2", "follower_3", "follower_4"]
    assert set(obs) == set(infos) == set(env.agents)
    seen_leave = seen_join = False
    while env.agents:
        before = list(env.agents)
        obs, rew, term, trunc, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        t = infos[before[0]]["time_s"]
        if abs(t - 1.0) < 1e-9:  # follower_3's last step: terminated, flagged, then removed
            seen_leave = True
            assert term["follower_3"] and infos["follower_3"]["left_platoon"] and not infos["follower_3"]["member"]
            assert rew["follower_3"] == 0.0 and not obs["follower_3"].any()
            assert not any(term[a] for a in before if a != "follower_3")
            assert "follower_3" not in env.agents
        if abs(t - 2.0) < 1e-9:  # follower_5 appears with its first observation
            seen_join = True
            assert set(obs) == set(before) | {"follower_5"} and not term["follower_5"]
            assert infos["follower_5"]["joined_platoon"] and infos["follower_5"]["member"]
            assert obs["follower_5"].any() and env.agents == ["follower_1", "follower_2", "follower_4", "follower_5"]
    assert seen_leave and seen_join
    parallel_api_test(_env(membership_events=((0.5, "leave", 2), (1.0, "join", 5)), episode_length_s=2.0), 40)


def test_a_leaver_is_no_collision_partner():
    # follower_2 leaves and slows down by 3 m/s; follower_3 closes the gap and passes it in the
    # adjacent lane: no collision, no end of the episode, and follower_2's rows are not scored
    env = _env(membership_events=((1.0, "leave", 2),), episode_length_s=25.0, action_mode="residual")
    env.reset(seed=0)
    while env.agents:
        _, rew, term, _, infos = env.step({a: np.zeros(1, np.float32) for a in env.agents})
        assert not any(term[a] for a in env.agents)
    core = env.core
    x = core.plant.ref_positions()[0]
    assert x[2] < x[3]  # the leaver is behind the follower that was behind it
    assert not core.collided[0].any() and core.truncated[0] and not core.terminated[0]
    assert np.isnan(core.spacing_error[0, 1]) and core.rewards[0, 1] == 0.0
    assert abs(core.spacing_error[0, 2]) < 1.0  # follower_3 follows follower_1 now


def test_membership_events_are_validated_naming_the_field():
    with pytest.raises(ParameterError, match=r"membership_events\[0\]\.vehicle = 6 is outside the followers \[1, 5\]"):
        _env(membership_events=((1.0, "leave", 6),))
    with pytest.raises(ParameterError, match=r"membership_events\[0\]\.time_s = 12.0 s is outside the episode"):
        _env(membership_events=((12.0, "leave", 1),))
    custom = Topology.custom(np.eye(5, k=-1), np.eye(5)[0])
    with pytest.raises(ParameterError, match="membership_events need a named topology"):
        _env(topology=custom, membership_events=((1.0, "leave", 1),))


def test_without_events_the_infos_and_agents_are_unchanged():
    env = _env()
    obs, infos = env.reset(seed=0)
    assert env.agents == env.possible_agents and "left_platoon" not in infos["follower_1"]


def test_adaptive_policy_follows_joins_and_leaves_as_the_core_law():
    """The baseline rebuilds the members' ranks from the observations: it drives as the core's
    own law (residual mode, action 0) up to the observations' float32 round-off."""
    from agents import AdaptiveLawPolicy

    def run(residual):
        env = _env(membership_events=EVENTS, action_mode="residual" if residual else "absolute")
        obs, _ = env.reset(seed=0)
        policy = None if residual else AdaptiveLawPolicy(env)
        if policy is not None:
            policy.reset(0)
        errs = []
        while env.agents:
            act = {a: np.zeros(1, np.float32) for a in env.agents} if residual else policy.act(obs)
            obs, *_ = env.step(act)
            errs.append(env.core.spacing_error[0].copy())
        return np.array(errs)

    law, policy = run(True), run(False)
    np.testing.assert_array_equal(np.isnan(law), np.isnan(policy))
    np.testing.assert_allclose(policy, law, rtol=0, atol=1e-5, equal_nan=True)
    assert np.nanmax(np.abs(law)) > 10.0  # the 12 m gap the leaver leaves


@pytest.mark.parametrize("name", ["acc", "ploeg", "path"])
def test_baselines_follow_joins_and_leaves(name):
    """ACC, Ploeg and PATH drive the members with their controllers resized at each event, as
    the driver's (``remove_follower`` / ``insert_follower``): the controller holds the members in
    rank order, the leaver and the pending joiner get no demand of theirs, nobody collides."""
    from agents.resolve import make_policy

    env = _env(membership_events=((1.0, "leave", 2), (2.0, "join", 5)), topology="PLF" if name == "path" else "PF")
    policy = make_policy(name, env)
    obs, _ = env.reset(seed=0)
    policy.reset(0)
    sizes = []
    while env.agents:
        obs, _, term, _, _ = env.step(policy.act(obs))
        sizes.append((policy.controller.n_followers, list(policy._by_rank)))
        assert not any(term[a] for a in term if a != "follower_2")
    assert sizes[0] == (4, [0, 1, 2, 3])  # follower_5 joins later
    assert sizes[10] == (3, [0, 2, 3])  # after follower_2 left at 1.0 s
    assert sizes[20] == (4, [0, 2, 3, 4]) and sizes[-1] == sizes[20]  # follower_5 joined at the tail at 2.0 s
    assert policy.controller.topology == Topology.named(env.config.topology, 4)
    assert not env.core.collided[0].any() and np.isfinite(env.core.spacing_error[0, [0, 2, 3, 4]]).all()


def test_trains_join_and_leave_too():
    """Trains: the leaver continues on a parallel track (no member, no collision partner) and
    the train behind it closes up; the joiner approaches from behind the tail and joins; the
    PettingZoo API holds."""
    from platoon_env import train_platoon_v0

    kw = dict(n_followers=3, randomize=False, episode_length_s=12.0, action_mode="residual")
    env = train_platoon_v0.parallel_env(membership_events=((4.0, "leave", 2), (8.0, "join", 3)), **kw)
    env.reset(seed=0)
    assert env.agents == ["follower_1", "follower_2"]
    seen = []
    while env.agents:
        _, _, term, trunc, infos = env.step({a: np.zeros(1, np.float32) for a in env.agents})
        seen.append(list(infos))
        assert not any(term[a] and not infos[a]["left_platoon"] for a in term)
    assert "follower_3" in seen[-1] and "follower_2" not in seen[-1]
    core = env.core
    assert core.truncated[0] and not core.collided[0].any()
    assert np.isnan(core.spacing_error[0, 1]) and np.isfinite(core.spacing_error[0, [0, 2]]).all()
    parallel_api_test(
        train_platoon_v0.parallel_env(
            n_followers=3, episode_length_s=2.0, membership_events=((0.5, "leave", 2), (1.0, "join", 3))
        ),
        30,
    )


def test_membership_events_are_kept_as_plain_sorted_tuples():
    from platoon_env.envs.config import CarPlatoonConfig
    from platoon_env.training.config import dumps

    cfg = CarPlatoonConfig(membership_events=[MembershipEvent(6, "join", 5), [3, "leave", 2, 1.5]])
    assert cfg.membership_events == ((3.0, "leave", 2, 1.5), (6.0, "join", 5))
    assert 'membership_events = [[3.0, "leave", 2, 1.5], [6.0, "join", 5]]' in dumps(
        {"env": {"membership_events": cfg.membership_events}}
    )


def _single_follower_env(learning_follower: int, episode_length_s: float):
    import gymnasium as gym

    return gym.make(
        "platoon_env/CarPlatoonSingleFollower-v0",
        learning_follower=learning_follower,
        membership_events=((1.0, "leave", 2),),
        n_followers=3,
        randomize=False,
        episode_length_s=episode_length_s,
    )


def test_a_single_follower_episode_ends_when_the_learner_leaves():
    env = _single_follower_env(learning_follower=2, episode_length_s=4.0)
    env.reset(seed=0)
    steps, terminated, truncated, info = 0, False, False, {}
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(np.zeros(1, np.float32))
        steps += 1
    # the leave is due at t = 1.0 s: the tenth 0.1 s step ends the learner's episode, terminated
    assert steps == 10 and terminated and not truncated
    assert info["learner"]["left_platoon"] and not info["learner"]["member"]
    # another follower leaving does not end the learner's episode
    env = _single_follower_env(learning_follower=1, episode_length_s=2.0)
    env.reset(seed=0)
    for _ in range(20):
        _, _, terminated, truncated, info = env.step(np.zeros(1, np.float32))
        assert not terminated
    assert truncated and info["learner"]["member"]


def test_random_joins_and_leaves_are_drawn_per_episode_from_the_seed():
    kw = dict(n_followers=4, episode_length_s=6.0, random_leave_probability=1.0, random_join_probability=0.5)
    env, again = car_platoon_v0.parallel_env(**kw), car_platoon_v0.parallel_env(**kw)
    plain = car_platoon_v0.parallel_env(n_followers=4, episode_length_s=6.0)
    draws = []
    for seed in range(8):
        _, info = env.reset(seed=seed)
        _, info_again = again.reset(seed=seed)
        _, info_plain = plain.reset(seed=seed)
        setup = env.core.episode[0]
        assert setup == again.core.episode[0]  # the same draw from the same seed
        # every other condition is the one the seed gives without random membership
        assert {k: v for k, v in setup.items() if k != "membership_events"} == plain.core.episode[0]
        events = setup["membership_events"]
        kinds = [e[1] for e in events]
        assert kinds.count("leave") == 1 and kinds.count("join") <= 1
        for t, kind, follower in events:
            assert 1.5 <= t <= 4.5  # the window (0.25, 0.75) of 6 s
            if kind == "join":
                assert follower == 4 and "follower_4" not in env.agents
        draws.append(tuple(events))
    assert len(set(draws)) == len(draws)  # different episodes, different events
    # the episode runs through the events: the leaver terminates with "left_platoon"
    env.reset(seed=3)
    (t_leave, _, leaver) = next(e for e in env.core.episode[0]["membership_events"] if e[1] == "leave")
    while env.agents:
        _, _, term, _, infos = env.step({a: np.zeros(1, np.float32) for a in env.agents})
        if f"follower_{leaver}" in infos and infos[f"follower_{leaver}"]["left_platoon"]:
            assert term[f"follower_{leaver}"] and abs(infos[f"follower_{leaver}"]["time_s"] - t_leave) < 0.1
            break
    else:
        raise AssertionError("the drawn leave did not happen")


def test_random_membership_passes_the_parallel_api_test_and_is_validated():
    env = car_platoon_v0.parallel_env(
        n_followers=3, episode_length_s=3.0, random_leave_probability=0.5, random_join_probability=0.5
    )
    parallel_api_test(env, num_cycles=60)
    with pytest.raises(ParameterError, match=r"random_leave_probability = 1.5 is outside the allowed range \[0, 1\]"):
        car_platoon_v0.parallel_env(random_leave_probability=1.5)
    with pytest.raises(ParameterError, match="do not combine with membership_events"):
        car_platoon_v0.parallel_env(random_leave_probability=0.5, membership_events=((1.0, "leave", 2),))
    with pytest.raises(ParameterError, match="need n_followers >= 2"):
        car_platoon_v0.parallel_env(n_followers=1, random_join_probability=0.5)
    with pytest.raises(ParameterError, match=r"random_event_window\[1\]"):
        car_platoon_v0.parallel_env(random_join_probability=0.5, random_event_window=(0.5, 1.2))
    # probabilities 0 (the default): no membership machinery, the same run as before
    assert not car_platoon_v0.parallel_env().core.membership_changes


def test_random_membership_in_the_parameter_sharing_vector_env_masks_the_slots_outside():
    from platoon_env.envs import TrainFollowerVecEnv

    env = TrainFollowerVecEnv(
        2, seed=0, n_followers=3, episode_length_s=4.0, random_leave_probability=1.0, random_join_probability=1.0
    )
    env.reset()
    member = []
    for _ in range(30):
        obs, rewards, _, infos = env.step(np.zeros((env.num_envs, 1), np.float32))
        m = np.array([i["member"] for i in infos])
        assert (obs[~m] == 0).all() and (rewards[~m] == 0).all()  # outside: zero observation, reward 0
        member.append(m)
    member = np.array(member)
    # each platoon: its last follower joins (out, then in), one other follower leaves (in, then out)
    for b in range(2):
        slots = member[:, 3 * b : 3 * b + 3]
        assert not slots[0, 2] and slots[-1, 2]
        assert (~slots[-1, :2]).sum() == 1 and slots[0, :2].all()
