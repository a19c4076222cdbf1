"""Named, versioned scenario suites: the conditions a platoon controller is compared under.

A :class:`Scenario` is an environment configuration (keyword arguments of
:class:`~platoon_env.envs.config.CarPlatoonConfig` / :class:`~platoon_env.envs.config.TrainPlatoonConfig`)
plus the reset seeds of its episodes. A :class:`Suite` holds one set of *conditions* (V2V delay
and loss, actuator lag and jerk limit, initial errors, masses, dry/wet, leader event) and lays
each of them out on three splits:

* ``train``: the built-in road / metro line, seeds ``TRAIN_SEEDS`` (for training);
* ``validation``: the built-in route, seeds ``VALIDATION_SEEDS`` (model selection, periodic
  evaluation during training);
* ``held-out``: routes shipped only for this purpose (``platoon_env/scenarios/data``, other
  grades, limits, curves and irregularity seeds; see ``bench/make_heldout_routes.py``) and seeds
  ``HELD_OUT_SEEDS``; training must never see them (``tests/scenarios`` asserts the splits are
  disjoint).

Within every scenario the seed draws what the env randomises per episode: start position on the
route, the leader's drive mode and speed-limit scaling, its initial speed, the initial spacing
errors within the condition's range and the irregularity realisation. Masses, surface and V2V
delay are fixed by the condition (their randomisation is off) unless the condition says
otherwise (``car-mismatch`` draws masses).

Suite names are stable (users cite them); a change of a suite's content bumps its ``version``,
which every result row records.

Joins and leaves (``car-join-leave``, ``train-join-leave``) use the env config field
``membership_events`` (:mod:`platoon_env.control.membership`; the parallel env's ``agents`` list
changes: a leaver's last step terminates it, a joiner appears with its first observation). The
conditions are a mid-platoon leave, a tail join, and a leave followed by a tail join; a follower
joining mid-platoon would need a gap opened for it, which nothing models, so none does. The
evaluation scores a follower only while it is a member (:mod:`platoon_env.scenarios.evaluate`).
"""

from __future__ import annotations

import dataclasses
import importlib.resources
from dataclasses import dataclass, field

from .._validation import ParameterError

SPLITS = ("train", "validation", "held-out")

#: reset seeds of each split (disjoint ranges)
TRAIN_SEEDS = range(0, 100_000)
VALIDATION_SEEDS = range(100_000, 100_020)
HELD_OUT_SEEDS = range(200_000, 200_020)

#: held-out routes per family (files in platoon_env/scenarios/data)
HELD_OUT_ROUTES = {
    "car": ("heldout_hilly_road.json", "heldout_urban_road.json"),
    "train": ("heldout_hilly_metro.json", "heldout_suburban_line.json"),
}

#: the env config field of the leader's emergency braking (episode time [s] at which the leader
#: brakes at its maximum to standstill); the ``*-emergency`` suites need it
EMERGENCY_FIELD = "leader_emergency_brake_s"

#: the env config field of joins and leaves; the ``*-join-leave`` suites need it
MEMBERSHIP_FIELD = "membership_events"

#: every scenario fixes these (masses, surface and delay come from the condition)
_BASE = {"randomize_mass": False, "randomize_friction": False, "randomize_delay": False}


def route_path(name: str):
    """Path of a held-out route file shipped with the package."""
    p = importlib.resources.files("platoon_env.scenarios") / "data" / name
    if not p.is_file():
        raise ParameterError(f"held-out route {name!r} is not in platoon_env/scenarios/data")
    return p


@dataclass(frozen=True)
class Scenario:
    """One condition on one route, with the reset seeds of its episodes."""

    name: str  #: ``<suite>/<split>/<condition>@<route>``, unique
    suite: str
    suite_version: int
    split: str
    family: str  #: "car" or "train"
    condition: str
    route: str | None  #: None: the built-in route; else a held-out route file name or a path
    config: dict = field(default_factory=dict)  #: env config keyword arguments (without route)
    seeds: range = range(0)

    def env_kwargs(self, **overrides) -> dict:
        """Keyword arguments for the family's parallel env (route resolved to a path)."""
        kw = dict(self.config)
        if self.route is not None:
            kw["route"] = str(route_path(self.route)) if self.route in HELD_OUT_ROUTES[self.family] else self.route
        kw.update(overrides)
        return kw

    def make_env(self, **overrides):
        """The PettingZoo parallel env of this scenario (``overrides``: more config fields)."""
        from .. import car_platoon_v0, train_platoon_v0

        mod = car_platoon_v0 if self.family == "car" else train_platoon_v0
        return mod.parallel_env(**self.env_kwargs(**overrides))

    def on_route(self, route: str) -> Scenario:
        """The same condition and seeds on another route (a JSON/CSV file)."""
        from pathlib import Path

        stem = Path(route).stem
        return dataclasses.replace(self, name=f"{self.suite}/{self.split}/{self.condition}@{stem}", route=str(route))

    @property
    def requires(self) -> tuple[str, ...]:
        """Env config fields this scenario needs that this version of the package may lack."""
        return tuple(f for f in (EMERGENCY_FIELD, MEMBERSHIP_FIELD) if f in self.config)

    def missing_fields(self) -> tuple[str, ...]:
        """The fields of :attr:`requires` that the env config does not have (empty: runnable)."""
        from ..envs.config import CarPlatoonConfig, TrainPlatoonConfig

        cls = CarPlatoonConfig if self.family == "car" else TrainPlatoonConfig
        have = {f.name for f in dataclasses.fields(cls)}
        return tuple(f for f in self.requires if f not in have)


@dataclass(frozen=True)
class Suite:
    """A named, versioned list of conditions of one vehicle family, laid out on the splits."""

    name: str
    version: int
    family: str
    description: str
    conditions: tuple  #: ((condition name, env config kwargs), ...)

    def scenarios(self, split: str = "held-out") -> tuple[Scenario, ...]:
        if split not in SPLITS:
            raise ParameterError(f"split = {split!r} is not one of the allowed values {SPLITS}")
        if split == "held-out":
            routes, seeds = HELD_OUT_ROUTES[self.family], HELD_OUT_SEEDS
        else:
            routes, seeds = (None,), TRAIN_SEEDS if split == "train" else VALIDATION_SEEDS
        out = []
        for cond, kw in self.conditions:
            for r in routes:
                where = "builtin" if r is None else r.rsplit(".", 1)[0]
                out.append(
                    Scenario(
                        name=f"{self.name}/{split}/{cond}@{where}",
                        suite=self.name,
                        suite_version=self.version,
                        split=split,
                        family=self.family,
                        condition=cond,
                        route=r,
                        config={**_BASE, **kw},
                        seeds=seeds,
                    )
                )
        return tuple(out)


def _family_suites(family: str) -> list[Suite]:
    from ..control.actuators import CAR_ACTUATOR_LAG_S, TRAIN_ACTUATOR_LAG_S

    car = family == "car"
    lag = CAR_ACTUATOR_LAG_S if car else TRAIN_ACTUATOR_LAG_S
    p = f"{family}-"
    vehicle = "car" if car else "train"
    lag_name = "CAR_ACTUATOR_LAG_S" if car else "TRAIN_ACTUATOR_LAG_S"
    # joins and leaves: cars on the default 5 followers, trains on 3 (of 2 by default: a leave
    # and a join need a third)
    mid, tail = (2, 5) if car else (2, 3)
    members = {} if car else {"n_followers": 3}
    return [
        Suite(
            p + "nominal",
            1,
            family,
            f"the paper's {vehicle} case: ideal V2V, ideal actuation, dry, nominal masses, +-0.25 m initial "
            "errors; PF and PLF",
            (("PF", {"topology": "PF"}), ("PLF", {"topology": "PLF"})),
        ),
        Suite(
            p + "actuator",
            1,
            family,
            f"first-order powertrain/brake lag ({lag:g} s = {lag_name}, and {2 * lag:g} s), with and "
            "without the drive mode's jerk limit; PF",
            (
                (f"lag{lag:g}", {"actuator_lag_s": lag}),
                (f"lag{lag:g}-jerk", {"actuator_lag_s": lag, "jerk_limit": True}),
                (f"lag{2 * lag:g}-jerk", {"actuator_lag_s": 2 * lag, "jerk_limit": True}),
            ),
        ),
        Suite(
            p + "v2v",
            1,
            family,
            "degraded V2V: delay 0.1-0.3 s with 10-30 % packet loss; PF",
            (
                ("delay0.1-loss0.1", {"delay_s": 0.1, "packet_loss": 0.1}),
                ("delay0.2-loss0.2", {"delay_s": 0.2, "packet_loss": 0.2}),
                ("delay0.3-loss0.3", {"delay_s": 0.3, "packet_loss": 0.3}),
            ),
        ),
        Suite(
            p + "errors",
            1,
            family,
            "large initial spacing errors, uniform in +-1 m and +-3 m; PF",
            (("err1", {"initial_spacing_error_m": (-1.0, 1.0)}), ("err3", {"initial_spacing_error_m": (-3.0, 3.0)})),
        ),
        Suite(
            p + "mismatch",
            1,
            family,
            "model mismatch: masses drawn per vehicle (x0.8-1.0, x1.2-1.5), wet surface, heavy and wet; PF",
            (
                ("light", {"randomize_mass": True, "mass_factor": (0.8, 1.0)}),
                ("heavy", {"randomize_mass": True, "mass_factor": (1.2, 1.5)}),
                ("wet", {"friction": "wet"}),
                ("heavy-wet", {"randomize_mass": True, "mass_factor": (1.2, 1.5), "friction": "wet"}),
            ),
        ),
        Suite(
            p + "emergency",
            1,
            family,
            "leader emergency braking to standstill at its maximum deceleration, 20 s or 40 s into the episode; PF",
            (("brake20", {EMERGENCY_FIELD: 20.0}), ("brake40", {EMERGENCY_FIELD: 40.0})),
        ),
        Suite(
            p + "join-leave",
            1,
            family,
            f"joins and leaves: follower_{mid} leaves mid-platoon at 20 s; follower_{tail} joins at the tail at "
            f"20 s; follower_{mid} leaves at 15 s and follower_{tail} joins at the tail at 35 s ({tail} "
            "followers); PF",
            (
                ("leave-mid", {**members, MEMBERSHIP_FIELD: ((20.0, "leave", mid),)}),
                ("join-tail", {**members, MEMBERSHIP_FIELD: ((20.0, "join", tail),)}),
                ("leave-then-join", {**members, MEMBERSHIP_FIELD: ((15.0, "leave", mid), (35.0, "join", tail))}),
            ),
        ),
    ]


SUITES: dict[str, Suite] = {s.name: s for fam in ("car", "train") for s in _family_suites(fam)}


def get_suite(name: str) -> Suite:
    """The suite of that name; an unknown name is an error listing the suites."""
    try:
        return SUITES[name]
    except KeyError:
        raise ParameterError(f"unknown suite {name!r}; allowed: {', '.join(SUITES)}") from None


def list_suites() -> list[Suite]:
    return list(SUITES.values())


__all__ = [
    "EMERGENCY_FIELD",
    "MEMBERSHIP_FIELD",
    "HELD_OUT_ROUTES",
    "HELD_OUT_SEEDS",
    "SPLITS",
    "SUITES",
    "TRAIN_SEEDS",
    "VALIDATION_SEEDS",
    "Scenario",
    "Suite",
    "get_suite",
    "list_suites",
    "route_path",
]
