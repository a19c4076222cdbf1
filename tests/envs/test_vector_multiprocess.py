"""The vector env on several processes (``n_processes``) equals the one-process env bit for bit;
a worker's errors reach the parent, a dead worker gives an error instead of a hang, close() joins.

Worker processes take a second or two to start: each env is built once per module."""

import os
import pickle
import signal
import time

import gymnasium as gym
import numpy as np
import pytest

import platoon_env  # noqa: F401  (registers the ids)
from platoon_env._validation import ParameterError
from platoon_env.envs import CarPlatoonVectorEnv, TrainPlatoonVectorEnv

# 10-step episodes: hundreds of steps cross many autoresets; the default followers (5 cars, 2
# trains): see test_car_block_shape_last_bit for 2 cars
KW = dict(episode_length_s=1.0)


def _pair(env_id, num_envs, **kw):
    """(env on 2 processes through make_vec, the same env on one process)."""
    env = gym.make_vec(env_id, num_envs=num_envs, n_processes=2, **KW, **kw)
    ref = gym.make_vec(env_id, num_envs=num_envs, **KW, **{k: v for k, v in kw.items() if k != "start_method"})
    return env, ref


@pytest.fixture(scope="module")
def car():
    env, ref = _pair("platoon_env/CarPlatoon-v0", 3)  # uneven groups: 2 in the parent, 1 in the worker
    yield env, ref
    env.close(), ref.close()


@pytest.fixture(scope="module")
def train():
    env, ref = _pair("platoon_env/TrainPlatoon-v0", 3)
    yield env, ref
    env.close(), ref.close()


@pytest.fixture(scope="module")
def single_spawn():
    # the single-follower layout (nested reward_terms infos), rendering, the "spawn" start method
    env, ref = _pair("platoon_env/CarPlatoonSingleFollower-v0", 2, start_method="spawn", render_mode="rgb_array")
    yield env, ref
    env.close(), ref.close()


def _assert_same(got, want):
    assert len(got) == len(want)
    for g, w in zip(got[:-1], want[:-1], strict=True):
        assert g.dtype == w.dtype and np.array_equal(g, w)
    gi, wi = got[-1], want[-1]
    assert gi.keys() == wi.keys()
    for k in wi:
        if isinstance(wi[k], dict):
            assert gi[k].keys() == wi[k].keys()
            for kk in wi[k]:
                assert np.array_equal(gi[k][kk], wi[k][kk]), (k, kk)
        else:
            assert gi[k].dtype == wi[k].dtype and np.array_equal(gi[k], wi[k]), k


def _rollout_equal(env, ref, n_steps, seed, autoresets=True):
    n = env.num_envs
    _assert_same(env.reset(seed=seed), ref.reset(seed=seed))
    rng = np.random.default_rng(seed)
    ended = np.zeros(n, dtype=bool)
    n_ended = 0
    for k in range(n_steps):
        a = rng.uniform(-1, 1, env.action_space.shape)
        a[ended] = np.nan  # ignored: those sub-environments autoreset this step
        if k == n_steps // 3:
            mask = np.zeros(n, dtype=bool)
            mask[-1] = True  # the worker's group
            opts = {"reset_mask": mask}
            _assert_same(env.reset(options=opts), ref.reset(options=opts))
            ended[mask] = False
            a[mask] = rng.uniform(-1, 1, a[mask].shape)
        if k == 2 * n_steps // 3:
            seeds = [seed + 100 + i for i in range(n)]
            _assert_same(env.reset(seed=seeds), ref.reset(seed=seeds))
            ended[:] = False
            a = rng.uniform(-1, 1, env.action_space.shape)
        got, want = env.step(a), ref.step(a)
        _assert_same(got, want)
        assert env.observation_space.contains(got[0])
        ended = got[2] | got[3]
        n_ended += int(ended.sum())
    assert n_ended > n or not autoresets  # the autoreset was exercised in every group


def test_car_equals_one_process(car):
    env, ref = car
    assert env.unwrapped.n_processes == 2 and env.unwrapped.groups == [(0, 2), (2, 3)]
    _rollout_equal(env, ref, 300, seed=5)


def test_train_equals_one_process(train):
    _rollout_equal(*train, 150, seed=9)


def test_single_follower_spawn_equals_one_process_and_renders(single_spawn):
    env, ref = single_spawn
    _rollout_equal(env, ref, 200, seed=2)
    frame = env.render()
    assert frame.ndim == 3 and np.array_equal(frame, ref.render())


def test_car_block_shape_last_bit():
    """The car kernel runs cars in SIMD blocks of 4; a platoon's cars in a block of another shape
    (its "packed tail", platoon_env/dynamics/car_kernel.py) may round a tyre force differently in
    the last bit. With 2 followers (3 cars) and B = 3 split 2 + 1, sub-environment 2's cars sit in
    such a block: the results agree to rounding, not bit for bit (the flags exactly)."""
    kw = dict(KW, n_followers=2)
    env = CarPlatoonVectorEnv(3, n_processes=2, **kw)
    ref = CarPlatoonVectorEnv(3, **kw)
    env.reset(seed=5), ref.reset(seed=5)
    rng = np.random.default_rng(5)
    for _ in range(60):
        a = rng.uniform(-1, 1, env.action_space.shape)
        got, want = env.step(a), ref.step(a)
        np.testing.assert_allclose(got[0], want[0], rtol=1e-6, atol=1e-6)  # float32 observations
        np.testing.assert_allclose(got[1], want[1], rtol=1e-12, atol=1e-12)
        assert np.array_equal(got[2], want[2]) and np.array_equal(got[3], want[3])
    env.close()


def test_outputs_are_not_the_shared_buffers(car):
    env, ref = car
    _assert_same(env.reset(seed=1), ref.reset(seed=1))
    a = np.zeros(env.action_space.shape)
    obs, r, te, tr, infos = env.step(a)
    ref.step(a)
    obs[:], r[:], infos["gap_m"][:] = 7.0, 7.0, 7.0  # the caller's arrays: the next step is unaffected
    _assert_same(env.step(a), ref.step(a))


def test_nonfinite_action_in_the_worker_group(car):
    env, ref = car
    _assert_same(env.reset(seed=3), ref.reset(seed=3))
    bad = np.zeros(env.action_space.shape)
    bad[2, 3] = np.inf  # sub-environment 2: the worker's
    with pytest.raises(ValueError, match=r"sub-environment 2: action of follower_4 is not finite") as got:
        env.step(bad)
    with pytest.raises(ValueError) as want:
        ref.step(bad)
    assert str(got.value) == str(want.value)
    a = np.full(env.action_space.shape, 0.3)
    _assert_same(env.step(a), ref.step(a))  # nothing advanced: still in step with the reference


def test_worker_side_message_names_the_global_index():
    env = CarPlatoonVectorEnv(1, _index_offset=4, **KW)  # as a worker holding sub-environment 4
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"sub-environment 4: action of follower_1"):
        env.step(np.array([[np.nan, 0.0, 0.0, 0.0, 0.0]]))


def test_worker_exception_reraised_in_parent(car):
    env, ref = car
    seeds = [1, 2, -3]  # the worker's seed is invalid
    with pytest.raises(Exception) as want:
        ref.reset(seed=seeds)
    with pytest.raises(type(want.value)) as got:
        env.reset(seed=seeds)
    assert str(got.value) == str(want.value)
    if hasattr(got.value, "add_note"):  # Python >= 3.11: the worker's traceback is a note
        assert "raised in worker process" in "".join(got.value.__notes__)
    _rollout_equal(env, ref, 20, seed=4, autoresets=False)  # the env works on


def test_close_joins_workers_and_dead_worker_errors():
    env = TrainPlatoonVectorEnv(2, n_processes=2, **KW)
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape))
    procs = [w.process for w in env._pool.workers]
    t = time.perf_counter()
    env.close()
    assert time.perf_counter() - t < 5.0
    assert all(not p.is_alive() and p.exitcode == 0 for p in procs)
    env.close()  # twice: nothing to do
    with pytest.raises(RuntimeError, match="stopped"):
        env.step(np.zeros(env.action_space.shape))

    env = CarPlatoonVectorEnv(2, n_processes=2, start_method="forkserver", **KW)
    env.reset(seed=0)
    proc = env._pool.workers[0].process
    os.kill(proc.pid, signal.SIGKILL)
    proc.join(5.0)
    t = time.perf_counter()
    with pytest.raises(RuntimeError, match=r"worker process \d+ \(sub-environments 1..1\) died \(exit code -9\)"):
        env.step(np.zeros(env.action_space.shape))
    assert time.perf_counter() - t < 5.0
    with pytest.raises(RuntimeError, match="stopped"):
        env.reset(seed=1)
    env.close()


def test_not_picklable(car):
    with pytest.raises(TypeError, match="n_processes > 1 cannot be pickled"):
        pickle.dumps(car[0].unwrapped)


@pytest.mark.parametrize("value", [0, 4, -1, 1.5, True, "2", None])
def test_bad_n_processes(value):
    with pytest.raises(ParameterError, match=r"CarPlatoonVectorEnv.n_processes = .* must be an integer in 1..num_envs"):
        CarPlatoonVectorEnv(3, n_processes=value, **KW)


def test_bad_spin_window_and_start_method():
    with pytest.raises(ParameterError, match="spin_window_s"):
        CarPlatoonVectorEnv(2, n_processes=2, spin_window_s=-1.0, **KW)
    with pytest.raises(ParameterError, match="start_method"):
        CarPlatoonVectorEnv(2, n_processes=2, start_method="thread", **KW)


def test_make_vec_refuses_vector_kwargs_in_vector_entry_point_mode():
    # why the README passes n_processes as a keyword, not in vector_kwargs
    with pytest.raises(gym.error.Error, match="vector_kwargs"):
        gym.make_vec("platoon_env/CarPlatoon-v0", num_envs=2, vector_kwargs={"n_processes": 2})


class _Deadline:
    """Fail (instead of hanging the suite) when the block takes longer than ``seconds``."""

    def __init__(self, seconds: int) -> None:
        self.seconds = seconds

    def _expired(self, signum, frame):
        raise TimeoutError(f"still blocked after {self.seconds} s: a hang")

    def __enter__(self):
        self.previous = signal.signal(signal.SIGALRM, self._expired)
        signal.alarm(self.seconds)

    def __exit__(self, *exc):
        signal.alarm(0)
        signal.signal(signal.SIGALRM, self.previous)


def test_interrupted_wait_then_the_next_command_waits_for_the_worker(car):
    """A step cut short after its send (KeyboardInterrupt in the wait, say) leaves the worker
    running it, or not yet awake: the next step first takes that reply, so the worker runs both
    steps, each on its own actions. Sent at once to a sleeping worker (whose wake-up takes a few
    hundred microseconds here), the second command would otherwise overwrite the first's."""
    env, ref = car
    _assert_same(env.reset(seed=8), ref.reset(seed=8))
    a1, a2 = np.full(env.action_space.shape, 0.7), np.full(env.action_space.shape, -0.4)
    env.unwrapped._group.step(a1[:2])  # the calling process's group of the cut-short step, first
    time.sleep(env.unwrapped._pool.spin_window_s + 0.05)  # the worker stopped spinning: asleep
    with _Deadline(30):
        env.unwrapped._pool.send_step(a1)  # the cut-short step: sent, its reply never taken
        got = env.step(a2)
    ref.step(a1)
    _assert_same(got, ref.step(a2))


def test_keyboard_interrupt_after_the_reply_was_taken(car, monkeypatch):
    """A KeyboardInterrupt right after the wait took the worker's count (the reply is in the
    block): the next command neither waits for that count again nor hangs."""
    from platoon_env.envs import _vector_workers

    env, ref = car
    _assert_same(env.reset(seed=9), ref.reset(seed=9))
    a1, a2 = np.full(env.action_space.shape, 0.3), np.full(env.action_space.shape, -0.2)
    real = _vector_workers.acquire

    def interrupted(sem, *args, **kwargs):
        taken = real(sem, *args, **kwargs)
        raise KeyboardInterrupt(f"after acquire returned {taken}")

    monkeypatch.setattr(_vector_workers, "acquire", interrupted)
    with pytest.raises(KeyboardInterrupt):
        env.step(a1)  # the calling process's group stepped, the worker's reply taken but not read
    monkeypatch.undo()
    ref.step(a1)
    with _Deadline(30):
        got = env.step(a2)
    _assert_same(got, ref.step(a2))


def test_large_reset_options_and_closing_after_a_failed_cut_short_command():
    env = CarPlatoonVectorEnv(2, n_processes=2, **KW)
    ref = CarPlatoonVectorEnv(2, **KW)
    big = {"note": np.zeros(250_000)}  # 2 MB through the pipe: more than its buffer
    with _Deadline(60):
        _assert_same(env.reset(seed=3, options=big), ref.reset(seed=3, options=big))
    procs = [w.process for w in env._pool.workers]
    env._pool.send_reset([0, -3], lambda start, stop: None)  # the worker's reset fails, its wait cut short
    t = time.perf_counter()
    env.close()  # takes the failed reply, then stops the worker as usual
    assert time.perf_counter() - t < 5.0
    assert all(not p.is_alive() and p.exitcode == 0 for p in procs)
    ref.close()


class _LargeErrorEnv(CarPlatoonVectorEnv):
    """A vector env whose reset of a group that does not start at 0 raises an error larger than
    the pipe's buffer (in the worker process)."""

    def reset(self, *, seed=None, options=None):
        if self._index_offset > 0:
            raise ValueError("x" * 300_000)
        return super().reset(seed=seed, options=options)


def test_worker_error_larger_than_the_pipe_buffer():
    # "fork": the worker has the test's class without importing this module
    env = _LargeErrorEnv(2, n_processes=2, start_method="fork", **KW)
    with _Deadline(60), pytest.raises(ValueError) as got:
        env.reset(seed=0)
    assert str(got.value) == "x" * 300_000
    env.close()
