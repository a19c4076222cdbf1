"""Routes for car and train platoons: elevation, speed limits, curvature, friction and
vertical irregularity, with loaders for JSON/CSV files and two shipped default routes."""

from platoon_env.route.io import (
    default_metro_line,
    default_road,
    load_route,
    route_from_dict,
    route_to_dict,
    save_route_json,
)
from platoon_env.route.irregularity import (
    IrregularitySpec,
    IrregularityTable,
    estimate_psd,
    german_track_profile,
    german_track_psd,
    iso8608_profile,
    iso8608_psd,
)
from platoon_env.route.route import Route, RouteSamples, RouteTables

__all__ = [
    "Route",
    "RouteSamples",
    "RouteTables",
    "IrregularitySpec",
    "IrregularityTable",
    "iso8608_profile",
    "iso8608_psd",
    "german_track_profile",
    "german_track_psd",
    "estimate_psd",
    "load_route",
    "save_route_json",
    "route_from_dict",
    "route_to_dict",
    "default_road",
    "default_metro_line",
]
