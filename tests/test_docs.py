"""The model documentation in docs/ stays in step with the code that cites it.

- every ``docs/...md#section`` the package, tests, benchmarks and README cite exists, heading
  included (a renamed section fails here);
- the Markdown links of docs/ and the README resolve to files and headings;
- nothing cites the old models file that was not part of the repository;
- the parameter tables quote the defaults the dataclasses actually have.
"""

from __future__ import annotations

import pathlib
import re
import subprocess

import pytest

from platoon_env.control.adaptive_law import AdaptiveLawParams
from platoon_env.dynamics.car_params import CarParams
from platoon_env.dynamics.coupler import DraftGearParams
from platoon_env.dynamics.rail_params import RailCarriageParams, TrainParams

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(page: pathlib.Path) -> set[str]:
    return {_slug(h) for h in re.findall(r"^#+ (.+)$", page.read_text(encoding="utf-8"), re.M)}


def _tracked_text_files() -> list[pathlib.Path]:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
        names = out.split()
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: walk the tree
        names = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if ".venv" not in p.parts]
    files = [ROOT / n for n in names if n.endswith((".py", ".md", ".toml"))]
    return [f for f in files if f.is_file()]


def test_docs_pages_exist():
    for page in ("index.md", "models/car.md", "models/rail.md", "models/control.md", "models/route.md"):
        assert (DOCS / page).is_file(), page


def test_every_cited_docs_section_exists():
    cited = 0
    for path in _tracked_text_files():
        if DOCS in path.parents:
            continue  # the pages' own links are checked below
        for page, anchor in re.findall(r"docs/((?:models/)?\w+\.md)(#[\w\-]+)?", path.read_text(encoding="utf-8")):
            cited += 1
            target = DOCS / page
            where = f"{path.relative_to(ROOT)} cites docs/{page}{anchor}"
            assert target.is_file(), where
            if anchor:
                assert anchor[1:] in _anchors(target), f"{where}: no such heading"
    assert cited >= 30  # the package cites the docs throughout


def test_markdown_links_resolve():
    pages = sorted(DOCS.rglob("*.md")) + [ROOT / "README.md"]
    for page in pages:
        for target, anchor in re.findall(r"\]\(([^)#\s:]*)(#[^)\s]+)?\)", page.read_text(encoding="utf-8")):
            if not target and not anchor:
                continue
            resolved = (page.parent / target).resolve() if target else page
            where = f"{page.relative_to(ROOT)} links {target}{anchor or ''}"
            assert resolved.exists(), where
            if anchor and resolved.suffix == ".md":
                assert anchor[1:] in _anchors(resolved), f"{where}: no such heading"


def test_nothing_cites_the_external_models_file():
    offenders = [
        str(p.relative_to(ROOT))
        for p in _tracked_text_files()
        if re.search(r"(?<![\w/])models\.md", p.read_text(encoding="utf-8"))
    ]
    assert offenders == []


#: units the parameter tables use, to SI
UNITS = {
    "": 1.0,
    "kg": 1.0,
    "t": 1e3,
    "m": 1.0,
    "mm": 1e-3,
    "kg m²": 1.0,
    "N": 1.0,
    "kN": 1e3,
    "MN": 1e6,
    "N/m": 1.0,
    "kN/m": 1e3,
    "MN/m": 1e6,
    "N s/m": 1.0,
    "kN s/m": 1e3,
    "W": 1.0,
    "kW": 1e3,
    "m/s": 1.0,
    "mm/s": 1e-3,
    "km/h": 1.0 / 3.6,
    "m/s²": 1.0,
    "s": 1.0,
    "rad/s": 1.0,
}
_ROW = re.compile(r"^\|\s*`(\w+)`[^|`]*\|\s*([-+0-9.eE]+)\s*([^|]*?)\s*\|", re.M)


@pytest.mark.parametrize(
    "page, defaults",
    [
        ("models/car.md", [CarParams()]),
        ("models/rail.md", [RailCarriageParams(), TrainParams(), DraftGearParams()]),
        ("models/control.md", [AdaptiveLawParams()]),
    ],
)
def test_parameter_tables_quote_the_code_defaults(page, defaults):
    checked = 0
    for field, number, unit in _ROW.findall((DOCS / page).read_text(encoding="utf-8")):
        owners = [d for d in defaults if hasattr(d, field)]
        if not owners:
            continue  # a row about something else (a method, an envelope)
        unit = re.sub(r"\s*per (axle|tyre|wheelset|bogie)$", "", unit)
        assert unit in UNITS, f"{page}: `{field}`: unit {unit!r} unknown to this test"
        value = float(number) * UNITS[unit]
        actual = getattr(owners[0], field)
        assert value == pytest.approx(float(actual), rel=1e-6), f"{page}: `{field}` = {number} {unit}, code {actual}"
        checked += 1
    assert checked >= 5, f"{page}: only {checked} parameter rows recognised"
