"""Rendezvous scenarios from TOML files (or the built-in HOMA Table 1 case), with clear errors."""
from __future__ import annotations

import tomllib
import warnings
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..cases import get_case
from ..constants import body as lookup_body
from ..elements import coe_to_rv, validate_coe
from ..time import DEFAULT_EPOCH, parse_epoch
from .problem import RendezvousProblem
from .run import SEARCH_DEFAULTS

TOP_KEYS = {"name", "epoch", "central", "impulses", "horizon_s", "dv_max_km_s", "r_min_km", "max_revs",
            "chaser", "target", "optimizer", "dynamics"}
DYNAMICS_KEYS = {"gravity", "third_bodies", "drag", "srp", "relativity", "ephemeris"}
DRAG_KEYS = {"cd_area_over_mass_m2_kg", "density", "harris_priester_n"}
SRP_KEYS = {"cr_area_over_mass_m2_kg", "shadow"}
# `--dynamics` shortcuts; "full": 20x20 EIGEN-6S, Sun, Moon, Harris-Priester drag and SRP for a spacecraft of
# Cd A/m = 2.2 x 0.01 m^2/kg and Cr A/m = 1.5 x 0.01 m^2/kg
DYNAMICS_PRESETS = {
    "two-body": None,
    "j2": {"gravity": "J2"},
    "full": {"gravity": [20, 20], "third_bodies": ["sun", "moon"], "drag": {"cd_area_over_mass_m2_kg": 0.022},
             "srp": {"cr_area_over_mass_m2_kg": 0.015}},
}
ORBIT_KINDS = {"coe_deg", "state", "case", "tle", "tle_file"}
ORBIT_KEYS = ORBIT_KINDS | {"satellite"}  # satellite: name or catalogue number within tle_file
TLE_EPOCH_WARNING_DAYS = 30.0  # SGP4 errors grow by about 1-3 km per day away from the element set's epoch
OPTIMIZER_DEFAULTS = asdict(SEARCH_DEFAULTS)  # the [optimizer] table's keys and defaults
OPTIMIZER_KEYS = set(OPTIMIZER_DEFAULTS)

# The HOMA paper (Shirazi, Ceberio, Lozano, IEEE AES Magazine 2021), Sec. 5.3, Table 1: 8 impulses,
# final time <= 131,700 s.
# The paper gives no impulse limit; 1.0 km/s is this project's default.
TABLE1 = {
    "name": "HOMA Table 1 rendezvous",
    "epoch": DEFAULT_EPOCH,
    "central": "earth",
    "impulses": 8,
    "horizon_s": 131700.0,
    "dv_max_km_s": 1.0,
    "max_revs": 1,
    "chaser": {"case": "homa-chaser"},
    "target": {"case": "homa-target"},
    "optimizer": dict(OPTIMIZER_DEFAULTS),
}


def _check_keys(where: str, table: dict, allowed: set):
    unknown = set(table) - allowed
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}; allowed: {', '.join(sorted(allowed))}")


def _orbit_kind(where: str, spec) -> tuple[str, object]:
    if not isinstance(spec, dict):
        raise ValueError(f"[{where}] must be a table with one of: {', '.join(sorted(ORBIT_KINDS))}")
    _check_keys(f"[{where}]", spec, ORBIT_KEYS)
    kinds = sorted(set(spec) & ORBIT_KINDS)
    if len(kinds) != 1:
        raise ValueError(f"[{where}] needs exactly one of {', '.join(sorted(ORBIT_KINDS))}, got {kinds or 'none'}")
    if "satellite" in spec and kinds[0] != "tle_file":
        raise ValueError(f"[{where}] satellite only applies with tle_file")
    return kinds[0], spec[kinds[0]]


def _orbit_tle(where: str, spec, base_dir: Path):
    """The TLE record of an orbit given as a TLE (tle, tle_file or a TLE case), else None."""
    from .. import sgp4

    kind, value = _orbit_kind(where, spec)
    if kind == "tle":
        if not (isinstance(value, list) and len(value) == 2 and all(isinstance(x, str) for x in value)):
            raise ValueError(f"[{where}] tle must be two strings [line1, line2]")
        return sgp4.parse_tle(*value, source=f"[{where}] tle")
    if kind == "tle_file":
        sats = sgp4.load(base_dir / str(value))
        chosen = sats.find(spec["satellite"]) if "satellite" in spec else sats[0]
        return chosen.tles[0]
    if kind == "case" and get_case(str(value)).tle is not None:
        return sgp4.parse_tle(*get_case(str(value)).tle)
    return None


def _orbit_state(where: str, spec, mu: float, epoch: str, tle) -> np.ndarray:
    from .. import sgp4

    if tle is not None:  # SGP4 to the scenario epoch, TEME -> GCRF
        days = abs(sum(parse_epoch(epoch)) - sum(tle.epoch_jd()))
        if days > TLE_EPOCH_WARNING_DAYS:
            warnings.warn(f"[{where}] the scenario epoch is {days:.0f} days from the TLE epoch "
                          f"{tle.epoch_iso()}; SGP4 loses accuracy that far out", stacklevel=3)
        return sgp4.states(sgp4.load(tle), 0.0, since=epoch, frame="gcrf")[0, 0]
    kind, value = _orbit_kind(where, spec)
    if kind == "case":
        coe = get_case(str(value)).coe()
    elif kind == "coe_deg":
        coe = np.array(value, float)
        if coe.shape != (6,):
            raise ValueError(f"[{where}] coe_deg must be 6 numbers [a_km, e, i, raan, argp, nu] (degrees)")
        coe[2:] = np.radians(coe[2:])
    else:
        state = np.array(value, float)
        if state.shape != (6,) or not np.all(np.isfinite(state)):
            raise ValueError(f"[{where}] state must be 6 finite numbers [x, y, z, vx, vy, vz] (km, km/s)")
        return state
    return np.asarray(coe_to_rv(validate_coe(coe, f"[{where}] elements"), mu))


def dynamics_from_dict(d) -> object:
    """A `ForceModel` from a [dynamics] table (its fields; drag and srp as tables of their fields), or
    "two-body" for None. Unknown keys are named with the valid ones."""
    from ..dynamics import Drag, ForceModel, SolarRadiationPressure

    if d is None:
        return "two-body"
    if not isinstance(d, dict):
        raise ValueError(f"[dynamics] must be a table with any of: {', '.join(sorted(DYNAMICS_KEYS))}")
    _check_keys("[dynamics]", d, DYNAMICS_KEYS)
    kwargs = dict(d)
    if isinstance(kwargs.get("gravity"), list):
        kwargs["gravity"] = tuple(kwargs["gravity"])
    kwargs["third_bodies"] = tuple(kwargs.get("third_bodies", ()))
    for key, cls, allowed in (("drag", Drag, DRAG_KEYS), ("srp", SolarRadiationPressure, SRP_KEYS)):
        if key in kwargs:
            if not isinstance(kwargs[key], dict):
                raise ValueError(f"[dynamics.{key}] must be a table with: {', '.join(sorted(allowed))}")
            _check_keys(f"[dynamics.{key}]", kwargs[key], allowed)
            try:
                kwargs[key] = cls(**kwargs[key])
            except TypeError as exc:
                raise ValueError(f"[dynamics.{key}]: {exc}") from None
    try:
        return ForceModel(**kwargs)
    except TypeError as exc:
        raise ValueError(f"[dynamics]: {exc}") from None


def dynamics_preset(name: str) -> dict | None:
    """The [dynamics] table of a `--dynamics` shortcut."""
    if name not in DYNAMICS_PRESETS:
        raise ValueError(f"--dynamics {name!r}: choose from {', '.join(DYNAMICS_PRESETS)}")
    return DYNAMICS_PRESETS[name]


def scenario_from_dict(d: dict, base_dir: Path | str = ".") -> tuple[RendezvousProblem, dict]:
    """(problem, optimizer settings) from a scenario dictionary (the TOML file's content).

    Orbits given as TLEs are propagated by SGP4 to the epoch; without an `epoch` key the epoch is then
    the later of the TLE epochs (otherwise time.DEFAULT_EPOCH). tle_file paths are relative to base_dir."""
    _check_keys("scenario", d, TOP_KEYS)
    for part in ("chaser", "target"):
        if part not in d:
            raise ValueError(f"scenario: missing [{part}] table")
    central = lookup_body(d.get("central", "earth"))
    tles = {part: _orbit_tle(part, d[part], Path(base_dir)) for part in ("chaser", "target")}
    if any(t is not None for t in tles.values()) and central.name != "earth":
        raise ValueError("scenario: TLE orbits need central = \"earth\"")
    latest_tle = max((t for t in tles.values() if t is not None), key=lambda t: sum(t.epoch_jd()), default=None)
    epoch = str(d.get("epoch", latest_tle.epoch_iso() if latest_tle else DEFAULT_EPOCH))
    parse_epoch(epoch)
    opt = dict(OPTIMIZER_DEFAULTS)
    opt_in = d.get("optimizer", {})
    _check_keys("[optimizer]", opt_in, OPTIMIZER_KEYS)
    for k, v in opt_in.items():
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ValueError(f"[optimizer] {k} must be a non-negative integer, got {v!r}")
        opt[k] = v
    kwargs = {}
    for key, cast in (("impulses", int), ("horizon_s", float), ("dv_max_km_s", float), ("r_min_km", float),
                      ("max_revs", int)):
        if key in d:
            value = d[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"scenario: {key} must be a number, got {value!r}")
            kwargs[key] = cast(value)
    problem = RendezvousProblem(_orbit_state("chaser", d["chaser"], central.mu, epoch, tles["chaser"]),
                                _orbit_state("target", d["target"], central.mu, epoch, tles["target"]),
                                epoch=epoch, central=central, dynamics=dynamics_from_dict(d.get("dynamics")),
                                name=str(d.get("name", "rendezvous")), **kwargs)
    return problem, opt


def load_scenario(path: str | Path | None, dynamics: str | None = None) -> tuple[RendezvousProblem, dict]:
    """Read a TOML scenario; None gives the built-in HOMA Table 1 case. dynamics: a `--dynamics` shortcut
    ("two-body", "j2", "full") that replaces the file's [dynamics] table."""
    if path is None:
        data, base = dict(TABLE1), Path(".")
    else:
        path = Path(path)
        if not path.exists():
            raise ValueError(f"scenario file {path} does not exist")
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"scenario file {path} is not valid TOML: {exc}") from None
        base = path.parent
        data.setdefault("name", path.stem)  # a scenario without a name is known by its file's
    if dynamics is not None:
        data = {k: v for k, v in data.items() if k != "dynamics"}
        if dynamics_preset(dynamics) is not None:
            data["dynamics"] = dynamics_preset(dynamics)
    return scenario_from_dict(data, base_dir=base)
