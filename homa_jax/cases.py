"""Named orbits (the HOMA orbit browser): the paper's examples, common mission orbits and user entries.

A case gives classical elements in km and degrees ([a, e, i, raan, argp, nu]) or a TLE, a central body
and an epoch. `get_case(name)` returns a `Case`; `Case.state()` its inertial state (km, km/s; for a TLE,
SGP4's osculating state turned to GCRF). User entries live in a JSON file (`user_catalogue_path()`:
$HOMA_JAX_ORBITS, else ~/.config/homa_jax/orbits.json); `save_case` adds to it and every lookup, in
Python and in `homa orbit --case`, sees them next to the built-in ones.
"""
from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .constants import EARTH, body as lookup_body
from .elements import coe_to_rv, rv_to_coe, validate_coe
from .time import DEFAULT_EPOCH

# Geosynchronous radius from the WGS-84 rotation rate: a = (mu / omega^2)^(1/3)
GEO_A_KM = (EARTH.mu / EARTH.rotation_rate**2) ** (1.0 / 3.0)


@dataclass(frozen=True)
class Case:
    name: str
    coe_deg: tuple[float, float, float, float, float, float] | None
    description: str
    central: str = "earth"
    epoch: str = DEFAULT_EPOCH
    tle: tuple[str, str] | None = None

    def __post_init__(self):
        if (self.coe_deg is None) == (self.tle is None):
            raise ValueError(f"case {self.name!r}: give exactly one of coe_deg and tle")
        if self.tle is not None:
            from .sgp4 import parse_tle

            tle = parse_tle(*self.tle, source=f"case {self.name!r}")
            object.__setattr__(self, "tle", tuple(self.tle))
            object.__setattr__(self, "epoch", tle.epoch_iso())
            if self.central != "earth":
                raise ValueError(f"case {self.name!r}: a TLE orbit is an Earth orbit")
        else:
            object.__setattr__(self, "coe_deg", tuple(float(x) for x in self.coe_deg))
            validate_coe(self.coe(), f"case {self.name!r}")
            lookup_body(self.central)

    def state(self, epoch=None) -> np.ndarray:
        """Inertial state (km, km/s); a TLE case is propagated by SGP4 to `epoch` (default: its own)."""
        if self.tle is None:
            return np.asarray(coe_to_rv(self.coe(), lookup_body(self.central).mu))
        from . import sgp4

        return sgp4.states(sgp4.load(*self.tle), 0.0, since=epoch or self.epoch, frame="gcrf")[0, 0]

    def coe(self) -> np.ndarray:
        """Elements [a, e, i, raan, argp, nu] in km and radians (osculating, for a TLE case)."""
        if self.tle is not None:
            return np.asarray(rv_to_coe(self.state(), EARTH.mu))
        c = np.array(self.coe_deg, dtype=float)
        c[2:] = np.radians(c[2:])
        return c


CASES = {c.name: c for c in [
    Case("homa-sec5.1", (14000.0, 0.5, 60.0, 80.0, 10.0, 170.0), "HOMA paper Sec. 5.1 orbit analysis"),
    Case("homa-fig7", ((7000.0 + 40000.0) / 2, (40000.0 - 7000.0) / (40000.0 + 7000.0), 30.0, 0.0, 0.0, 0.0),
         "HOMA paper Fig. 7 ballistic view, rp = 7000 km, ra = 40000 km (i, angles not given: 30, 0, 0, 0)"),
    Case("homa-fig8", (20000.0, 0.7, 30.0, 0.0, 0.0, 0.0), "HOMA paper Fig. 8 anomalies, e = 0.7 (a not given)"),
    Case("homa-fig9", (28000.0, 0.3, 60.0, 30.0, 190.0, 0.0), "HOMA paper Fig. 9 ground track (5 days)"),
    Case("homa-hpop", (19000.0, 0.45, 65.0, 5.0, 25.0, 0.0), "HOMA paper Table 4 HPOP validation, at perigee"),
    Case("homa-chaser", (7000.0, 0.0, 60.0, 0.0, 205.0, 3.0), "HOMA paper Table 1 rendezvous chaser"),
    Case("homa-target", (30000.0, 0.1, 0.0, 80.0, 225.0, 120.0), "HOMA paper Table 1 rendezvous target"),
    Case("iss", (6795.0, 0.0005, 51.64, 0.0, 0.0, 0.0), "ISS-like low Earth orbit, ~417 km"),
    Case("sso", (7078.0, 0.001, 98.19, 0.0, 90.0, 0.0), "Sun-synchronous, ~700 km"),
    Case("geo", (GEO_A_KM, 0.0, 0.0, 0.0, 0.0, 0.0), "Geostationary"),
    Case("geo-inclined", (GEO_A_KM, 0.0, 30.0, 0.0, 0.0, 0.0), "Geosynchronous, circular, inclined: figure eight"),
    Case("geo-teardrop", (GEO_A_KM, 0.1, 30.0, 0.0, 90.0, 0.0),
         "Geosynchronous, e = 0.1, i = 30, perigee at the highest latitude: teardrop"),
    Case("geo-slanted-eight", (GEO_A_KM, 0.1, 30.0, 0.0, 0.0, 0.0),
         "Geosynchronous, e = 0.1, i = 30, perigee at the node: slanted figure eight"),
    Case("molniya", (26554.0, 0.72, 63.4, 0.0, 270.0, 0.0), "Molniya, 12 h, apogee over the north"),
    Case("gps", (26560.0, 0.0, 55.0, 0.0, 0.0, 0.0), "GPS-like medium Earth orbit"),
    Case("iridium-162", None, "HOMA paper Table 3 / Figs. 16-21: IRIDIUM 162 TLE (SGP4)",
         tle=("1 43482U 18047G   18177.64341180  .00000099  00000-0  23569-4 0  9999",
              "2 43482  86.4507 225.5608 0002381 102.6517 257.4950 14.43275512005031")),
]}


def user_catalogue_path() -> Path:
    return Path(os.environ.get("HOMA_JAX_ORBITS", Path.home() / ".config" / "homa_jax" / "orbits.json"))


def load_user_cases(path=None) -> dict[str, Case]:
    """The user's saved orbits (an empty dict when the file does not exist); bad entries are named."""
    path = Path(path) if path is not None else user_catalogue_path()
    if not path.is_file():
        return {}
    try:
        entries = json.loads(path.read_text())["cases"]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ValueError(f"orbit catalogue {path} is not a JSON object with a 'cases' list: {exc}") from None
    out = {}
    for i, entry in enumerate(entries):
        try:
            case = Case(**{**entry, "coe_deg": entry.get("coe_deg"), "tle": entry.get("tle")})
        except (TypeError, ValueError) as exc:
            raise ValueError(f"orbit catalogue {path}, entry {i + 1}: {exc}") from None
        out[case.name] = case
    return out


def all_cases(path=None) -> dict[str, Case]:
    return {**CASES, **load_user_cases(path)}


def save_case(case: Case, path=None, *, overwrite: bool = False) -> Path:
    """Add a case to the user catalogue (JSON); names are case-insensitive and cannot shadow built-ins."""
    path = Path(path) if path is not None else user_catalogue_path()
    key = case.name.strip().lower()
    if not key or key in CASES:
        raise ValueError(f"{case.name!r} is {'empty' if not key else 'a built-in case'}; choose another name")
    cases = load_user_cases(path)
    if key in cases and not overwrite:
        raise ValueError(f"the catalogue {path} already has {key!r} (pass overwrite=True to replace it)")
    cases[key] = Case(**{**asdict(case), "name": key})
    entries = []
    for c in cases.values():
        d = asdict(c)
        entries.append({k: v for k, v in d.items() if v is not None and not (k == "epoch" and c.tle)})
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"cases": entries}, indent=1))
    return path


def get_case(name: str, path=None) -> Case:
    key = name.strip().lower()
    cases = all_cases(path)
    if key not in cases:
        raise ValueError(f"unknown orbit case {name!r}; known cases: {', '.join(cases)}")
    return cases[key]
