"""The renderer (``platoon_env.envs.rendering``): frames, what they show, their cost, human mode.

The 10 ms per frame target is measured by ``bench/bench_render.py``; here the bound is loose
(50 ms of CPU time) so that a loaded CI machine does not fail it, yet a full redraw per frame
(about 250 ms of CPU) would.
"""

import time

import numpy as np
import pytest

from platoon_env import car_platoon_v0, train_platoon_v0
from platoon_env.envs.rendering import PlatoonRenderer, RenderSnapshot


def _law_env(module, **kw):
    # residual mode with action 0 drives exactly as the adaptive law: a platoon that keeps together
    env = module.parallel_env(render_mode="rgb_array", action_mode="residual", randomize=False, **kw)
    env.reset(seed=0)
    return env


def _step(env, n=1):
    for _ in range(n):
        env.step({a: np.zeros(1) for a in env.agents})


@pytest.mark.parametrize("module", [car_platoon_v0, train_platoon_v0])
def test_snapshot_is_the_core_state(module):
    env = _law_env(module, n_followers=2)
    _step(env, 3)
    snap = env.core.render_snapshot(0)
    assert isinstance(snap, RenderSnapshot)
    info = env.core.platoon_info(0)
    assert snap.time_s == pytest.approx(info["time_s"]) and snap.time_s == pytest.approx(0.3)
    np.testing.assert_allclose(snap.spacing_error_m, info["spacing_error_m"])
    np.testing.assert_allclose(snap.gap_m, info["gap_m"])
    assert snap.speed_mps[0] == pytest.approx(info["leader_speed_mps"])
    # each vehicle's extent is its length (trains: six carriages), leader first and ahead
    length = snap.front_m - snap.rear_m
    want = env.config.vehicle_length_m * (6 if module is train_platoon_v0 else 1)
    np.testing.assert_allclose(length, want, rtol=0.01)
    assert np.all(np.diff(snap.front_m) < 0)
    # the bumper gap is the distance between the rear of the one ahead and the front of the one behind
    np.testing.assert_allclose(snap.rear_m[:-1] - snap.front_m[1:], snap.gap_m, atol=0.05)
    env.close()


@pytest.mark.parametrize("module", [car_platoon_v0, train_platoon_v0])
def test_frames_shape_and_change_with_state(module):
    env = _law_env(module, n_followers=2)
    first = env.render()
    assert first.dtype == np.uint8 and first.shape == (500, 800, 3) and first.flags.c_contiguous
    again = env.render()
    np.testing.assert_array_equal(first, again)  # same state: the same picture
    _step(env, 20)
    later = env.render()
    changed = np.any(later != first, axis=2)
    # the labels (time, speeds, gaps) and the traces move: part of the frame changes (the title
    # line's time at least, in its top rows), but the axes and their ticks (the background) stay
    assert changed[:30].any() and 0.0005 < changed.mean() < 0.5
    assert later is not env.render()  # every frame is a copy the caller may keep
    env.close()


def test_frame_redraws_when_the_view_must_change():
    env = car_platoon_v0.parallel_env(render_mode="rgb_array", n_followers=2, randomize=False)
    env.reset(seed=0)
    env.render()
    # absolute mode, action 0: the followers stay while the leader drives away, out of the first view
    for _ in range(100):
        env.step({a: np.zeros(1) for a in env.agents})
        frame = env.render()
    snap = env.core.render_snapshot(0)
    assert snap.front_m[0] - snap.rear_m[-1] > 60.0  # stretched far beyond the 29 m at the start
    # the view followed: the leader (red, alpha 0.9 on white) and the followers (blue) are in it
    red = np.all(np.abs(frame.astype(int) - (217, 60, 61)) < 12, axis=2)
    blue = np.all(np.abs(frame.astype(int) - (53, 132, 187)) < 12, axis=2)
    assert red[:200].sum() > 100 and blue[:200].sum() > 100
    env.close()


def test_render_time_per_frame_loose_bound():
    env = _law_env(car_platoon_v0)
    env.render()  # builds the figure and the glyphs
    cpu = []
    for _ in range(15):
        _step(env)
        c0 = time.process_time()
        env.render()
        cpu.append(time.process_time() - c0)
    assert np.median(cpu) < 0.050
    env.close()


def test_history_records_reset_and_steps():
    env = _law_env(car_platoon_v0, n_followers=2)
    renderer = PlatoonRenderer("rgb_array")
    renderer.reset(env)
    _step(env, 5)
    for _ in range(5):
        renderer.record(env)
    assert renderer.n_recorded == 6
    assert renderer.render(env).shape == (500, 800, 3)
    renderer.reset(env)
    assert renderer.n_recorded == 1
    renderer.close()
    env.close()


def test_render_after_pickle_starts_a_new_history():
    import pickle

    env = _law_env(car_platoon_v0, n_followers=2)
    _step(env, 2)
    env.render()
    clone = pickle.loads(pickle.dumps(env))
    assert clone.render().shape == (500, 800, 3)
    env.close()
    clone.close()
