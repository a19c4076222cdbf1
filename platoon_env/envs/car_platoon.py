"""PettingZoo parallel environment of a car platoon (each follower is an agent)."""

from __future__ import annotations

from ._parallel import PlatoonParallelEnv
from .config import CarPlatoonConfig

_COMMON_DOC = """
    ## Observation space

    Per agent a flat ``Box(-obs_clip, obs_clip, (D,), float32)``, the same shape for every agent (parameter
    sharing works); every entry is a physical value divided by its scale (config fields ``*_scale*``) and
    clipped to ``[-obs_clip, obs_clip]`` (default 10). ``env.observation_names`` lists them:

    | entries | meaning | scale |
    |---|---|---|
    | `speed`, `accel` | own speed, own acceleration (the centre of mass's mean over the last period) | `speed_scale_mps`, `accel_scale_mps2` |
    | `spacing_error` | gap to the vehicle ahead minus the desired gap (positive: too far) | `position_scale_m` |
    | `gap_rate` | speed of the vehicle ahead minus own (range sensor) | `relative_speed_scale_mps` |
    | `prev_action`, `rank` | previous (clipped) action, platoon rank / N | - |
    | `leader_*` (5) | mask, leader position minus own minus the desired offset, leader speed minus own, leader acceleration, age of the data | as above, `age_scale_s` |
    | `preview_*` (4) | mask, speed limit at the leader's front, next limit, distance to it | `speed_scale_mps`, `distance_scale_m` |
    | `rank<o>_*` (5 per slot) | one slot per relative rank ``o`` the topology links (PF: -1; BD: -1, +1; TPF: -2, -1): mask, position error ``p_j - p_i - D_ij``, speed difference, acceleration, age | as above |

    Entries an agent cannot receive under its topology (no link; follower_1's predecessor is the leader,
    which sits in the leader slot) are zero with mask 0. Received data pass through the V2V channel
    (delay, loss, beacon period); the own entries and the range sensor (`spacing_error`, `gap_rate`) do not.

    ## Action space

    Per agent ``Box(-1, 1, (1,), float32)``: a normalised acceleration demand; +1 is the drive mode's
    maximum acceleration, -1 its maximum deceleration (``action_mode="absolute"``, the default). With
    ``action_mode="residual"`` the demand is the adaptive spacing law's plus ``residual_scale_mps2``
    times the action (the law runs for every follower every step; action 0 is the law). Values outside [-1, 1] are clipped; NaN or inf raises
    ``ValueError`` naming the agent. The demand is clipped to the mode's limits, optionally rate limited at
    its jerk limit (``jerk_limit``, off by default as in the simulation driver), delayed by the first-order
    powertrain/brake lag ``actuator_lag_s`` (0 by default), becomes a force ``m_eq a + resistance(v) + m g sin(grade)`` (the feed-forward of the simulation driver)
    and goes through the vehicle's traction/brake blending and limits.

    ## Rewards

    Per agent and step ``r = -(w_spacing (e / position_scale)^2 + w_relative_speed (dv / relative_speed_scale)^2
    + w_jerk (j / jerk_scale)^2 + w_energy P / power_scale + w_safety max(0, (safety_gap - g) / safety_gap)^2)``
    with ``e`` the spacing error, ``dv`` the gap rate, ``j`` the jerk of the period-mean acceleration of the
    vehicle's centre of mass (suspension vibration filtered out), ``P`` the traction power and
    ``g`` the bumper gap (terms capped at 100 each after their scales). A bumper gap below ``min_gap_m``
    is a collision: that agent loses ``collision_penalty`` plus every remaining step at the largest
    per-step cost (``config.max_step_cost``), so that crashing never pays, and the episode terminates
    for all agents. ``collision_cost="penalty"`` charges ``collision_penalty`` alone (a bounded
    value target for learners; the penalty must then exceed the cost of driving the episode out).
    ``infos[agent]["reward_terms"]`` has the terms.

    ## Episode end

    Terminated: a collision. Truncated: after ``episode_length_s`` (default 60 s), when the leader
    reaches the route end, or on a numerical failure of the multibody solver, which is no end of
    the task (``info["numerical_failure"]`` True with ``info["failure_message"]``; observations stay
    finite, rewards 0, no collision is flagged).

    ## Infos

    Per agent (SI): ``spacing_error_m``, ``gap_m`` (bumper gap), ``relative_speed_mps``, ``speed_mps``,
    ``accel_mps2``, ``accel_command_mps2``, ``force_demand_n``, ``traction_power_w``, ``jerk_mps3``,
    ``reward_terms``, ``collision``, ``numerical_failure``, ``time_s``. ``state()`` gives the global state
    for centralised critics (positions relative to the leader, speeds, accelerations, spacing errors,
    time, limits).

    ## Randomisation

    Per episode from the reset seed (``randomize=False`` switches all off; each has its own switch):
    start position on the route, leader drive mode, speed-limit scaling and initial speed
    (``randomize_speed_profile``), initial spacing errors, masses, dry/wet surface, irregularity
    realisation (from a pool of ``irregularity_pool``), V2V delay. ``env.core.episode[0]`` records the draw.

    ## Version history

    * v0: first release.
"""


class CarPlatoonParallelEnv(PlatoonParallelEnv):
    __doc__ = (
        """Car platoon: the followers of a platoon of 2D multibody cars are the agents.

    ## Description

    A leader under cruise control drives the speed limits of a road (built-in: 10 km, rolling
    elevation, ISO 8608 class B irregularity, seven speed changes); ``n_followers`` cars (default 5)
    follow it, each controlled by its agent, at a desired spacing (constant 12 m between car centres,
    or constant time headway). The cars are 2D multibody vehicles (carbody pitch and bounce, axles,
    suspensions, Magic Formula tyres) integrated at 0.1 ms in one compiled call per control period
    (default 0.1 s; the simulation driver uses 10 ms). Agents know what their information-flow
    topology (PF, PLF, BD, BDL, TPF, TPLF) lets them receive.

    ## Arguments

    ``parallel_env(render_mode=None, **kwargs)`` or ``parallel_env(config=CarPlatoonConfig(...))``: every
    field of :class:`~platoon_env.envs.config.CarPlatoonConfig` (documented there with its SI default):
    ``n_followers``, ``topology``, ``spacing_policy``/``spacing_m``/``standstill_m``/``headway_s``, ``route``,
    ``irregularity`` ("A".."E" or None), ``friction``, ``delay_s``, ``packet_loss``, ``beacon_period_s``,
    ``control_period_s``, ``episode_length_s``, ``drive_mode``, ``jerk_limit``, ``actuator_lag_s``, reward weights ``w_*`` and
    ``collision_penalty``, observation scales, randomisation switches and ranges, ``car`` (CarParams).
    A bad value raises ``ParameterError`` naming the field and the allowed values.
"""
        + _COMMON_DOC
    )

    config_class = CarPlatoonConfig
    metadata = {
        "render_modes": ["human", "rgb_array"],
        "name": "car_platoon_v0",
        "is_parallelizable": True,
        "render_fps": 10,
    }
