"""Can a vehicle drive a route? Grades against traction, brakes and adhesion.

A route is infeasible for a vehicle when somewhere on it

- the vehicle cannot climb: on the steepest uphill grade the traction it may use at a crawl
  (its envelope at standstill, ``traction_fraction`` of it for a platoon whose leader keeps a
  reserve for the followers, and no more than the surface's adhesion on the driven axles or
  motor wheelsets) does not exceed the running resistance plus ``m g sin(grade)``; or
- the vehicle cannot hold: on the steepest grade, uphill or downhill, its full brake (within
  the adhesion of every axle or wheelset) does not exceed ``m g sin(grade)``.

Such a route is refused where the route meets the vehicle (the simulation drivers and the
environments call :func:`check_route_feasible` when they are built), with the station and the
grade named, instead of a platoon that stalls or runs away halfway.
"""

from __future__ import annotations

import math

import numpy as np

from .._validation import ParameterError, check_range


def _vehicle_numbers(vehicle, surface: str) -> tuple[float, float, float, float, float, str]:
    """(climbing force at a crawl, holding force, resistance at a crawl, mass, g, description)."""
    from .car_params import CarParams
    from .rail_params import TrainParams

    crawl = 0.1  # m/s: a crawl, where the traction envelope is at its force limit
    if isinstance(vehicle, CarParams):
        g = vehicle.gravity_mps2
        what = "car"
    elif isinstance(vehicle, TrainParams):
        g = vehicle.carriage.gravity_mps2
        what = f"train {vehicle.layout}"
    else:
        raise ParameterError(
            f"check_route_feasible: vehicle must be a CarParams or a TrainParams, got {type(vehicle).__name__}"
        )
    traction = min(vehicle.traction_limit_n(crawl), vehicle.adhesion_force_limit_n(surface, False))
    hold = min(vehicle.max_brake_force_n(0.0), vehicle.adhesion_force_limit_n(surface, True))
    return traction, hold, float(vehicle.running_resistance_n(crawl)), vehicle.mass_kg, g, what


def feasible_grades(vehicle, surface: str, traction_fraction: float = 1.0) -> tuple[float, float]:
    """Steepest uphill grade the vehicle can climb and steepest grade it can hold (dz/dx) on
    ``surface`` ("dry", "wet", for roads also "snow", "ice")."""
    check_range("feasible_grades", "traction_fraction", traction_fraction, 0.0, 1.0, lo_open=True)
    traction, hold, resistance, mass, g, _ = _vehicle_numbers(vehicle, surface)
    weight = mass * g

    def grade(force: float) -> float:
        s = min(max(force / weight, 0.0), 0.999)
        return s / math.sqrt(1.0 - s * s)  # tan of the angle whose sine is s

    return grade(traction_fraction * traction - resistance), grade(hold)


def check_route_feasible(
    route, vehicle, *, surface: str | None = None, traction_fraction: float = 1.0, owner: str = "route"
) -> None:
    """Raise :class:`ParameterError` naming the station and the grade where ``vehicle`` cannot
    climb or hold ``route`` on ``surface`` (default: the route's friction)."""
    surface = route.friction if surface is None else surface
    climb, hold = feasible_grades(vehicle, surface, traction_fraction)
    _, _, _, _, _, what = _vehicle_numbers(vehicle, surface)
    stations = np.asarray(route.distance_m)
    grades = np.asarray(route.station_grades())
    k_up = int(np.argmax(grades))
    if grades[k_up] > climb:
        share = (
            "" if traction_fraction == 1.0 else f" with {traction_fraction:.0%} of its traction (the leader's reserve)"
        )
        raise ParameterError(
            f"{owner}: route {route.name!r} is infeasible: grade {100 * grades[k_up]:.2f} % at station "
            f"{stations[k_up]:.1f} m exceeds the {100 * climb:.2f} % that the {what} can climb on a {surface} "
            f"surface{share} (traction envelope and adhesion)"
        )
    k_any = int(np.argmax(np.abs(grades)))
    if abs(grades[k_any]) > hold:
        raise ParameterError(
            f"{owner}: route {route.name!r} is infeasible: grade {100 * grades[k_any]:.2f} % at station "
            f"{stations[k_any]:.1f} m exceeds the {100 * hold:.2f} % on which the {what} can hold with its "
            f"brakes on a {surface} surface (brake envelope and adhesion)"
        )


__all__ = ["check_route_feasible", "feasible_grades"]
