"""PettingZoo parallel environment of a train platoon (virtual coupling; each follower train is an agent)."""

from __future__ import annotations

from ._parallel import PlatoonParallelEnv
from .car_platoon import _COMMON_DOC
from .config import TrainPlatoonConfig


class TrainPlatoonParallelEnv(PlatoonParallelEnv):
    __doc__ = (
        """Train platoon (virtual coupling): the follower trains of a platoon of metro trains are the agents.

    ## Description

    A leader train under cruise control drives the speed limits of a metro line (built-in: 9 km,
    German low-disturbance track irregularity); ``n_followers`` trains (default 2) follow it, each driven
    by its agent, 49 m between the centres of the adjacent carriages of adjacent trains (a 30 m gap) or
    at a constant time headway. Each train is 6 carriages (T-M-M-M-M-T, 53.3 t each) with bogies,
    wheelsets, Polach wheel-rail creep and draft-gear couplers; the whole platoon is integrated at
    0.1 ms in one compiled call per control period (default 0.1 s). A train's whole-train demand is
    split over its carriages by the traction/dynamic-brake/friction-brake blending
    (:func:`~platoon_env.dynamics.rail_params.distribute_train_force`). The controller coordinate of a
    train is its front carriage's centre; the spacing error uses the rear carriage of the train ahead.

    ## Arguments

    ``parallel_env(render_mode=None, **kwargs)`` or ``parallel_env(config=TrainPlatoonConfig(...))``: every
    field of :class:`~platoon_env.envs.config.TrainPlatoonConfig` (the car fields with train defaults:
    ``spacing_m`` 49, ``irregularity`` "low"/"high"/None, ``drive_mode`` "normal"/"fast", position scale
    20 m, acceleration scale 1 m/s^2, power scale 2 MW, ``min_gap_m`` 2, ``safety_gap_m`` 15) plus
    ``train`` (TrainParams). Mass randomisation scales each train's carbody masses.
"""
        + _COMMON_DOC
    )

    config_class = TrainPlatoonConfig
    metadata = {
        "render_modes": ["human", "rgb_array"],
        "name": "train_platoon_v0",
        "is_parallelizable": True,
        "render_fps": 10,
    }
