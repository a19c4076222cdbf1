"""Route files: load and save routes as JSON or CSV, and the two shipped default routes.

JSON schema (``.json``)::

    {
      "name": "Default road",                    # required, non-empty string
      "kind": "road",                            # required, "road" | "track"
      "friction": "dry",                         # optional (default "dry"): dry|wet|snow|ice
                                                 #   (tracks: dry|wet)
      "comment": "free text",                    # optional, ignored by the loader
      "elevation": {                             # required, stations of the elevation profile
        "distance_m": [0, 10, 20, ...],          #   starts at 0, strictly increasing, >= 2
        "elevation_m": [45.0, 45.2, 45.3, ...]   #   same length
      },
      "speed_limits": [                          # required, piecewise-constant segments
        {"start_m": 0, "limit_kmh": 60},         #   first start 0, strictly increasing;
        {"start_m": 1200, "limit_kmh": 80}       #   "limit_mps" may be given instead
      ],
      "curvature": [                             # optional (default: straight throughout)
        {"start_m": 0, "radius_m": null},        #   null = straight; signed radius (m),
        {"start_m": 800, "radius_m": 600}        #   positive = left-hand curve;
      ],                                         #   "curvature_1pm" may be given instead
      "irregularity": null                       # optional (default null = smooth), or
          | {"kind": "iso8608", "road_class": "C", "seed": 1}       # roads
          | {"kind": "track", "level": "low", "seed": 1}            # tracks
          | {"distance_m": [...], "z_m": [...]}                     # measured table (m)
    }

A synthetic irregularity may also carry its band (``n_min_cpm``, ``n_max_cpm``, cycle/m) and,
for ISO 8608, ``waviness``; omitted values take the defaults of
:class:`~platoon_env.route.irregularity.IrregularitySpec`. Unknown keys are errors (they are
usually typos). JSON errors name the file and the field path, with 0-based list indices as a
programmer reads them, e.g. ``road.json, field 'speed_limits[2].limit_kmh': -10 is outside
the allowed range (0, 540] km/h``.

CSV schema (``.csv``), one row per elevation station::

    distance_m,elevation_m,speed_limit_kmh[,radius_m][,irregularity_m]

* ``distance_m`` starts at 0 and strictly increases; ``elevation_m`` in m;
* ``speed_limit_kmh``: the limit from this station to the next. A segment starts at every row
  where the value changes. The last row ends the route, so its value starts nothing;
* ``radius_m`` (optional): signed curve radius from this station on, empty or ``inf`` for
  straight; segments start where the value changes, as for the speed limit;
* ``irregularity_m`` (optional): measured vertical irregularity (m) at the station, used as an
  :class:`~platoon_env.route.irregularity.IrregularityTable`.

A CSV file carries no name, kind or friction: :func:`load_route` takes them as keywords
(defaults: the file stem, "road", "dry"). CSV errors name the row as a spreadsheet shows it
(the header is row 1, the first data row is row 2; this is also the line number in a text
editor) and the column, e.g. ``route.csv row 17, field 'elevation_m': 'abc' is not a number``.
"""

from __future__ import annotations

import csv
import dataclasses
import errno
import functools
import importlib.resources
import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from platoon_env._validation import ParameterError
from platoon_env.route.irregularity import IrregularitySpec, IrregularityTable
from platoon_env.route.route import MAX_ABS_CURVATURE_1PM, MAX_SPEED_LIMIT_MPS, Route

SUPPORTED_SUFFIXES = (".csv", ".json")
KMH_PER_MPS = 3.6
_MAX_LIMIT_KMH = MAX_SPEED_LIMIT_MPS * KMH_PER_MPS
_MIN_ABS_RADIUS_M = 1.0 / MAX_ABS_CURVATURE_1PM

CSV_REQUIRED_COLUMNS = ("distance_m", "elevation_m", "speed_limit_kmh")
CSV_OPTIONAL_COLUMNS = ("radius_m", "irregularity_m")

_JSON_REQUIRED = ("name", "kind", "elevation", "speed_limits")
_JSON_OPTIONAL = ("friction", "comment", "curvature", "irregularity")


# ---------------------------------------------------------------------------------- errors
def _error(where: str, field: str, message: str) -> ParameterError:
    return ParameterError(f"{where}, field '{field}': {message}")


def _to_number(value: Any, where: str, field: str) -> float:
    """A finite float from a JSON number or a CSV cell; the error names where and the field."""
    if isinstance(value, bool):  # JSON true/false would otherwise pass as 1/0
        raise _error(where, field, f"{value!r} is not a number")
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            raise _error(where, field, f"{value!r} is not a number") from None
    elif isinstance(value, (int, float)):
        number = float(value)
    else:
        raise _error(where, field, f"{value!r} is not a number")
    if not math.isfinite(number):
        raise _error(where, field, f"{value!r} is not a finite number")
    return number


def _check_limit_kmh(value: float, where: str, field: str) -> float:
    if not 0.0 < value <= _MAX_LIMIT_KMH:
        raise _error(where, field, f"{value:g} is outside the allowed range (0, {_MAX_LIMIT_KMH:g}] km/h")
    return value


def _radius_to_curvature(radius: float | None, where: str, field: str) -> float:
    """Curvature (1/m) from a signed radius (m); ``None`` (straight) gives 0."""
    if radius is None or math.isinf(radius):
        return 0.0
    if abs(radius) < _MIN_ABS_RADIUS_M:
        raise _error(
            where,
            field,
            f"{radius:g} is outside the allowed range |radius| >= {_MIN_ABS_RADIUS_M:g} m (null or inf for straight)",
        )
    return 1.0 / radius


def _check_increasing(values: Sequence[float], describe: Callable[[int], tuple[str, str]]) -> None:
    """Strictly increasing from 0; ``describe(i)`` gives (where, field) of item ``i``."""
    if values and values[0] != 0.0:
        where, field = describe(0)
        raise _error(where, field, f"{values[0]:g} must be 0 (the route starts at 0 m)")
    for i in range(1, len(values)):
        if values[i] <= values[i - 1]:
            where, field = describe(i)
            raise _error(where, field, f"{values[i]!r} is not greater than the previous {values[i - 1]!r}")


def _check_keys(obj: Any, where: str, field: str, required: Sequence[str], optional: Sequence[str] = ()) -> None:
    if not isinstance(obj, Mapping):
        raise _error(where, field, f"expected an object with keys {tuple(required) + tuple(optional)}, got {obj!r:.80}")
    for key in required:
        if key not in obj:
            raise _error(where, field, f"missing key {key!r} (required keys {tuple(required)})")
    unknown = [k for k in obj if k not in required and k not in optional]
    if unknown:
        raise _error(where, field, f"unknown key {unknown[0]!r}; allowed keys {tuple(required) + tuple(optional)}")


def _wrap_route_errors(where: str, build: Callable[[], Any]) -> Any:
    """Prefix a validation error raised while building a Route with the file name."""
    try:
        return build()
    except ParameterError as exc:
        raise ParameterError(f"{where}: {exc}") from None


# ------------------------------------------------------------------------------------ JSON
def route_from_dict(data: Mapping[str, Any], source: str = "route") -> Route:
    """Build a :class:`Route` from the JSON schema of this module; ``source`` prefixes errors."""
    where = source
    _check_keys(data, where, "<top level>", _JSON_REQUIRED, _JSON_OPTIONAL)

    elevation = data["elevation"]
    _check_keys(elevation, where, "elevation", ("distance_m", "elevation_m"))
    distance = _number_list(elevation["distance_m"], where, "elevation.distance_m")
    heights = _number_list(elevation["elevation_m"], where, "elevation.elevation_m")
    _check_increasing(distance, lambda i: (where, f"elevation.distance_m[{i}]"))

    starts, limits_mps = [], []
    for i, seg in enumerate(_list(data["speed_limits"], where, "speed_limits")):
        f = f"speed_limits[{i}]"
        _check_keys(seg, where, f, ("start_m",), ("limit_kmh", "limit_mps"))
        if ("limit_kmh" in seg) == ("limit_mps" in seg):
            raise _error(where, f, "give exactly one of 'limit_kmh' and 'limit_mps'")
        starts.append(_to_number(seg["start_m"], where, f"{f}.start_m"))
        if "limit_kmh" in seg:
            kmh = _check_limit_kmh(_to_number(seg["limit_kmh"], where, f"{f}.limit_kmh"), where, f"{f}.limit_kmh")
            limits_mps.append(kmh / KMH_PER_MPS)
        else:
            mps = _to_number(seg["limit_mps"], where, f"{f}.limit_mps")
            _check_limit_kmh(mps * KMH_PER_MPS, where, f"{f}.limit_mps (as km/h)")
            limits_mps.append(mps)
    _check_increasing(starts, lambda i: (where, f"speed_limits[{i}].start_m"))

    c_starts, curvature = [0.0], [0.0]
    if data.get("curvature") is not None:
        c_starts, curvature = [], []
        for i, seg in enumerate(_list(data["curvature"], where, "curvature")):
            f = f"curvature[{i}]"
            _check_keys(seg, where, f, ("start_m",), ("radius_m", "curvature_1pm"))
            if ("radius_m" in seg) == ("curvature_1pm" in seg):
                raise _error(where, f, "give exactly one of 'radius_m' (null for straight) and 'curvature_1pm'")
            c_starts.append(_to_number(seg["start_m"], where, f"{f}.start_m"))
            if "radius_m" in seg:
                radius = None if seg["radius_m"] is None else _to_number(seg["radius_m"], where, f"{f}.radius_m")
                curvature.append(_radius_to_curvature(radius, where, f"{f}.radius_m"))
            else:
                curvature.append(_to_number(seg["curvature_1pm"], where, f"{f}.curvature_1pm"))
        _check_increasing(c_starts, lambda i: (where, f"curvature[{i}].start_m"))

    irregularity = _irregularity_from_json(data.get("irregularity"), where)
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise _error(where, "name", f"{name!r} must be a non-empty string")

    return _wrap_route_errors(
        where,
        lambda: Route(
            name=name,
            distance_m=distance,
            elevation_m=heights,
            speed_limit_start_m=starts,
            speed_limit_mps=limits_mps,
            curvature_start_m=c_starts,
            curvature_1pm=curvature,
            friction=data.get("friction", "dry"),
            irregularity=irregularity,
            kind=data["kind"],
        ),
    )


def _list(value: Any, where: str, field: str) -> list:
    if not isinstance(value, list) or not value:
        raise _error(where, field, f"expected a non-empty list, got {value!r:.80}")
    return value


def _number_list(value: Any, where: str, field: str) -> list[float]:
    return [_to_number(v, where, f"{field}[{i}]") for i, v in enumerate(_list(value, where, field))]


def _irregularity_from_json(obj: Any, where: str):
    if obj is None:
        return None
    field = "irregularity"
    if isinstance(obj, Mapping) and "kind" not in obj:
        _check_keys(obj, where, field, ("distance_m", "z_m"))
        distance = _number_list(obj["distance_m"], where, f"{field}.distance_m")
        z = _number_list(obj["z_m"], where, f"{field}.z_m")
        return _wrap_route_errors(f"{where}, field '{field}'", lambda: IrregularityTable(distance, z))
    _check_keys(obj, where, field, ("kind",), ("road_class", "level", "seed", "n_min_cpm", "n_max_cpm", "waviness"))
    kwargs = dict(obj)
    for key in ("n_min_cpm", "n_max_cpm", "waviness"):
        if key in kwargs:
            kwargs[key] = _to_number(kwargs[key], where, f"{field}.{key}")
    return _wrap_route_errors(f"{where}, field '{field}'", lambda: IrregularitySpec(**kwargs))


def _readable(value: float, forward: Callable[[float], float], inverse: Callable[[float], float]):
    """A round number ``r`` close to ``forward(value)`` with ``inverse(r) == value`` exactly,
    or None when no such number exists.

    Used so that a saved file shows ``"limit_kmh": 60`` yet reloads to the identical float
    (``inverse`` must be the very expression the loader uses).
    """
    candidate = round(forward(value), 9)
    if candidate == int(candidate):
        candidate = int(candidate)
    return candidate if inverse(candidate) == value else None


def route_to_dict(route: Route) -> dict[str, Any]:
    """The JSON-schema dictionary of ``route``; :func:`route_from_dict` rebuilds an equal Route."""
    speed_limits = []
    for start, mps in zip(route.speed_limit_start_m.tolist(), route.speed_limit_mps.tolist(), strict=True):
        kmh = _readable(mps, lambda v: v * KMH_PER_MPS, lambda c: c / KMH_PER_MPS)
        if kmh is not None:
            speed_limits.append({"start_m": _plain(start), "limit_kmh": kmh})
        else:
            speed_limits.append({"start_m": _plain(start), "limit_mps": mps})
    curvature = []
    for start, k in zip(route.curvature_start_m.tolist(), route.curvature_1pm.tolist(), strict=True):
        if k == 0.0:
            curvature.append({"start_m": _plain(start), "radius_m": None})
            continue
        radius = _readable(k, lambda v: 1.0 / v, lambda c: 1.0 / c)
        if radius is not None:
            curvature.append({"start_m": _plain(start), "radius_m": radius})
        else:
            curvature.append({"start_m": _plain(start), "curvature_1pm": k})
    return {
        "name": route.name,
        "kind": route.kind,
        "friction": route.friction,
        "elevation": {
            "distance_m": [_plain(v) for v in route.distance_m.tolist()],
            "elevation_m": [_plain(v) for v in route.elevation_m.tolist()],
        },
        "speed_limits": speed_limits,
        "curvature": curvature,
        "irregularity": _irregularity_to_json(route.irregularity),
    }


def _plain(value: float) -> float | int:
    """Integral floats as ints (``1200`` rather than ``1200.0``): shorter files, same value."""
    return int(value) if value.is_integer() and abs(value) < 2**53 else value


def _irregularity_to_json(irr) -> dict[str, Any] | None:
    if irr is None:
        return None
    if isinstance(irr, IrregularityTable):
        return {"distance_m": irr.distance_m.tolist(), "z_m": irr.z_m.tolist()}
    out: dict[str, Any] = {"kind": irr.kind}
    if irr.kind == "iso8608":
        out["road_class"] = irr.road_class
    else:
        out["level"] = irr.level
    out["seed"] = irr.seed
    # Only write what differs from the defaults, so the files stay as short as the schema.
    default = IrregularitySpec(kind=irr.kind, road_class=irr.road_class, level=irr.level, seed=irr.seed)
    for key in ("n_min_cpm", "n_max_cpm", "waviness"):
        if getattr(irr, key) != getattr(default, key):
            out[key] = getattr(irr, key)
    return out


def _format_json(obj: Any, indent: int = 0) -> str:
    """JSON with one key per line but each list of numbers or small objects on one line."""
    pad = "  " * (indent + 1)
    if isinstance(obj, dict) and any(isinstance(v, (dict, list)) for v in obj.values()):
        items = [f"{pad}{json.dumps(k)}: {_format_json(v, indent + 1)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + "  " * indent + "}"
    if isinstance(obj, list) and obj and all(isinstance(v, dict) for v in obj):
        items = [f"{pad}{json.dumps(v)}" for v in obj]
        return "[\n" + ",\n".join(items) + "\n" + "  " * indent + "]"
    return json.dumps(obj)


def save_route_json(route: Route, path: str | Path, comment: str | None = None) -> Path:
    """Write ``route`` as JSON (schema above); :func:`load_route` reads back an equal Route.

    ``comment`` (e.g. where the data come from) is stored under "comment", which the loader
    ignores. Returns the path written.
    """
    path = Path(path)
    data = route_to_dict(route)
    if comment is not None:
        data = {"name": data.pop("name"), "comment": str(comment), **data}
    path.write_text(_format_json(data) + "\n", encoding="utf-8")
    return path


# ------------------------------------------------------------------------------------- CSV
def _route_from_csv(path: Path, name: str | None, kind: str, friction: str) -> Route:
    fname = path.name
    with path.open(newline="", encoding="utf-8-sig") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            raise ParameterError(f"{fname}: the file is empty; expected the header {','.join(CSV_REQUIRED_COLUMNS)}")
        columns = [h.strip() for h in header]
        allowed = CSV_REQUIRED_COLUMNS + CSV_OPTIONAL_COLUMNS
        for col in columns:
            if col not in allowed:
                raise ParameterError(f"{fname} row 1: unknown column {col!r}; allowed columns {allowed}")
            if columns.count(col) > 1:
                raise ParameterError(f"{fname} row 1: column {col!r} appears twice")
        for col in CSV_REQUIRED_COLUMNS:
            if col not in columns:
                raise ParameterError(f"{fname} row 1: missing column {col!r}; required columns {CSV_REQUIRED_COLUMNS}")

        table: dict[str, list] = {col: [] for col in columns}
        rows: list[int] = []
        for cells in reader:
            row = reader.line_num
            if not any(c.strip() for c in cells):
                continue  # blank line
            if len(cells) != len(columns):
                raise ParameterError(
                    f"{fname} row {row}: expected {len(columns)} fields ({','.join(columns)}), got {len(cells)}"
                )
            where = f"{fname} row {row}"
            for col, cell in zip(columns, cells, strict=True):
                cell = cell.strip()
                if col == "radius_m":
                    value = None if cell == "" or cell.lower() in ("inf", "+inf") else _to_number(cell, where, col)
                    table[col].append(_radius_to_curvature(value, where, col))
                    continue
                value = _to_number(cell, where, col)
                if col == "speed_limit_kmh":
                    _check_limit_kmh(value, where, col)
                table[col].append(value)
            rows.append(row)

    if len(rows) < 2:
        raise ParameterError(f"{fname}: {len(rows)} data row(s); at least 2 stations are required")
    distance = table["distance_m"]
    _check_increasing(distance, lambda i: (f"{fname} row {rows[i]}", "distance_m"))

    def segments(values: list[float]) -> tuple[list[float], list[float]]:
        # A segment starts where the value changes; the last row ends the route.
        starts, seg_values = [distance[0]], [values[0]]
        for i in range(1, len(values) - 1):
            if values[i] != seg_values[-1]:
                starts.append(distance[i])
                seg_values.append(values[i])
        return starts, seg_values

    starts, limits_kmh = segments(table["speed_limit_kmh"])
    c_starts, curvature = segments(table["radius_m"]) if "radius_m" in table else ([0.0], [0.0])
    irregularity = IrregularityTable(distance, table["irregularity_m"]) if "irregularity_m" in table else None
    return _wrap_route_errors(
        fname,
        lambda: Route(
            name=name if name is not None else path.stem,
            distance_m=distance,
            elevation_m=table["elevation_m"],
            speed_limit_start_m=starts,
            speed_limit_mps=[v / KMH_PER_MPS for v in limits_kmh],
            curvature_start_m=c_starts,
            curvature_1pm=curvature,
            friction=friction,
            irregularity=irregularity,
            kind=kind,
        ),
    )


# ------------------------------------------------------------------------------ public API
def load_route(
    path: str | Path,
    *,
    name: str | None = None,
    kind: str | None = None,
    friction: str | None = None,
) -> Route:
    """Load a route from a ``.json`` or ``.csv`` file (schemas in the module docstring).

    ``name``, ``kind`` and ``friction`` fill in what a CSV file cannot carry (defaults: the
    file stem, "road", "dry"); for a JSON file, when given, they override the file's values.

    Raises:
        ParameterError: unsupported suffix, or invalid content (naming the row/field).
        FileNotFoundError: the file does not exist.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise ParameterError(
            f"{path}: unsupported route file suffix {path.suffix!r}; allowed suffixes {SUPPORTED_SUFFIXES}"
        )
    if not path.is_file():
        raise FileNotFoundError(errno.ENOENT, "route file not found", str(path))
    if suffix == ".csv":
        return _route_from_csv(path, name, kind or "road", friction or "dry")
    route = _route_from_json_text(path.read_text(encoding="utf-8"), path.name)
    overrides = {k: v for k, v in (("name", name), ("kind", kind), ("friction", friction)) if v is not None}
    return _wrap_route_errors(path.name, lambda: route if not overrides else _replace(route, overrides))


def _replace(route: Route, overrides: dict[str, Any]) -> Route:
    return dataclasses.replace(route, **overrides)


def _route_from_json_text(text: str, source: str) -> Route:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ParameterError(f"{source}: not valid JSON ({exc})") from None
    return route_from_dict(data, source)


@functools.cache
def _packaged_route(filename: str) -> Route:
    # importlib.resources finds the file inside an installed wheel as well as in a checkout.
    resource = importlib.resources.files("platoon_env.route").joinpath("data", filename)
    return _route_from_json_text(resource.read_text(encoding="utf-8"), filename)


def default_road() -> Route:
    """The shipped 10 km road (synthetic, in the spirit of the paper's car case).

    Rolling elevation (|grade| <= 6 %), seven speed-limit changes, dry, ISO 8608 class B
    irregularity (seed 2022). Generated by ``bench/make_default_routes.py``. Routes are
    immutable, so the same cached object is returned on every call.
    """
    return _packaged_route("default_road.json")


def default_metro_line() -> Route:
    """The shipped metro line (synthetic, in the spirit of the paper's train case).

    About 9 km of track, gentle grades (<= 3 %), a few curves (R 300 - 1000 m), speed limits
    up to 80 km/h, dry, German low-disturbance irregularity (seed 2022). Generated by
    ``bench/make_default_routes.py``; the same cached object is returned on every call.
    """
    return _packaged_route("default_metro_line.json")


__all__ = [
    "load_route",
    "save_route_json",
    "route_from_dict",
    "route_to_dict",
    "default_road",
    "default_metro_line",
    "CSV_REQUIRED_COLUMNS",
    "CSV_OPTIONAL_COLUMNS",
    "SUPPORTED_SUFFIXES",
]
