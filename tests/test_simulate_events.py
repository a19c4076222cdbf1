"""The simulation driver: cars leaving and joining a running platoon, and a lossy, delayed V2V channel."""

import h5py
import numpy as np
import pytest

from platoon_env._validation import ParameterError
from platoon_env.simulate import MembershipEvent, simulate_car_platoon


def _errors(path):
    with h5py.File(path / "records.h5") as f:
        t = f["time_s"][...]
        e = np.array([f[f"platoon/spacing_error_{k}_m"][...] for k in range(1, 7)])
    return t, e


def test_supervised_car_closes_a_gap_below_its_limit(tmp_path):
    # the same leave as below, supervised: car 4 closes the 12 m gap, never above its limit by
    # more than the supervision's tolerance, and without it the same car exceeds the limit
    events = [MembershipEvent(25.0, "leave", 3)]
    kw = dict(n_cars=7, duration_s=60.0, events=events, irregularity=False, progress=False)
    free = simulate_car_platoon(None, supervision=None, **kw)
    s = simulate_car_platoon(tmp_path, **kw)
    tol = s["supervision"]["tolerance_mps"]
    assert max(free["max_overspeed_mps"]) > 2 * tol  # unsupervised, the gap is closed above the limit
    assert max(s["max_overspeed_mps"]) <= tol
    t, e = _errors(tmp_path)
    k_leave = np.searchsorted(t, 25.02)
    assert e[3, k_leave] == pytest.approx(12.0, abs=0.1)
    assert e[3, -1] < 0.5 * e[3, k_leave]  # closing, below the limit


def test_split_and_merge_mid_run_have_bounded_transients(tmp_path):
    # car 3 leaves at 25 s (car 4 closes a 12 m gap); car 6, approaching in the adjacent lane,
    # joins at the tail at 30 s about 11 m short of its slot
    events = [MembershipEvent(25.0, "leave", 3), MembershipEvent(30.0, "join", 6)]
    # without the speed supervision: car 4 may run above the limit to close the gap (with it, it
    # closes at most at its limit, 0.3 m/s faster than the leader: test_supervised_car_closes_a_gap_below_its_limit)
    s = simulate_car_platoon(
        tmp_path, n_cars=7, duration_s=45.0, events=events, irregularity=False, progress=False, supervision=None
    )
    assert not s["numerical_failure"] and s["string_stability_l2"] == []
    t, e = _errors(tmp_path)
    after = t >= 20.0
    # the cars ahead of the events do not notice them (their laws did not change)
    assert np.abs(e[:2, after]).max() < 0.01
    # car 3 is outside the platoon after it left, car 6 before it joined
    assert np.isnan(e[2, t > 25.05]).all() and np.isfinite(e[2, t < 24.95]).all()
    assert np.isnan(e[5, t < 29.95]).all() and np.isfinite(e[5, t > 30.05]).all()
    # car 4 now follows car 2: a 12 m error that it closes without coming closer than 10 m
    k_leave = np.searchsorted(t, 25.02)
    assert e[3, k_leave] == pytest.approx(12.0, abs=0.1)
    assert e[3, after].min() > -2.0
    assert np.abs(e[3, t >= 35.0]).max() < 0.05
    # the joiner starts far from its slot and settles without overshoot into the car ahead
    k_join = np.searchsorted(t, 30.02)
    assert e[5, k_join] > 5.0
    assert np.nanmin(e[5]) > -0.5
    assert np.abs(e[5, t >= 40.0]).max() < 0.05
    assert s["max_abs_spacing_error_m"][2] is not None  # car 3 was a member until 25 s


def test_membership_events_are_validated():
    with pytest.raises(ParameterError, match=r"events\[0\]\.vehicle = 0 is outside the followers \[1, 5\]"):
        simulate_car_platoon(None, duration_s=1.0, events=[MembershipEvent(1.0, "leave", 0)], progress=False)
    with pytest.raises(ParameterError, match="kind"):
        simulate_car_platoon(None, duration_s=1.0, events=[MembershipEvent(1.0, "merge", 2)], progress=False)
    with pytest.raises(ParameterError, match="follower 2 leaves twice"):
        simulate_car_platoon(
            None,
            duration_s=1.0,
            progress=False,
            events=[MembershipEvent(1.0, "leave", 2), MembershipEvent(2.0, "leave", 2)],
        )


def test_law_keeps_working_under_delay_and_packet_loss():
    ideal = simulate_car_platoon(None, duration_s=30.0, irregularity=False, progress=False)
    lossy = simulate_car_platoon(
        None, duration_s=30.0, irregularity=False, progress=False, delay_s=0.1, packet_loss=0.1, seed=3
    )
    assert not lossy["numerical_failure"]
    worst_ideal, worst_lossy = max(ideal["max_abs_spacing_error_m"]), max(lossy["max_abs_spacing_error_m"])
    # the channel costs something: the start-up transient grows faster along the PF platoon
    # (0.27 m at the tail against 0.15 m; 0.99 m without the received accelerations in the
    # prediction over the data's age) ...
    assert 1.2 * worst_ideal < worst_lossy < 0.5
    # ... but once the leader runs at a steady speed the errors are back to the ideal ones
    assert max(lossy["steady_abs_spacing_error_m"]) < 0.01


def test_joins_and_leaves_under_a_delayed_lossy_channel(tmp_path):
    # the channel follows the membership as the law does (rank space): before, the first
    # transmit after a leave raised on the channel's held state of the old platoon size
    events = [MembershipEvent(25.0, "leave", 3), MembershipEvent(30.0, "join", 6)]
    s = simulate_car_platoon(
        tmp_path,
        n_cars=7,
        duration_s=45.0,
        events=events,
        irregularity=False,
        progress=False,
        supervision=None,
        delay_s=0.1,
        packet_loss=0.1,
        seed=3,
    )
    assert not s["numerical_failure"] and not any(s["collision"])
    t, e = _errors(tmp_path)
    # car 4 closes the 12 m gap car 3 left, the joiner settles into its slot, as on an ideal channel
    k_leave = np.searchsorted(t, 25.02)
    assert e[3, k_leave] == pytest.approx(12.0, abs=0.2)
    assert e[3, t >= 20.0].min() > -2.0 and np.abs(e[3, t >= 40.0]).max() < 0.2
    assert np.nanmin(e[5]) > -1.0 and np.abs(e[5, t >= 42.0]).max() < 0.2
