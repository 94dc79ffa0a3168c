"""Rendezvous scenarios from TOML files (or the built-in HOMA Table 1 case), with clear errors."""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from ..cases import get_case
from ..constants import body as lookup_body
from ..elements import coe_to_rv, validate_coe
from ..time import parse_epoch
from .problem import RendezvousProblem

TOP_KEYS = {"name", "epoch", "central", "impulses", "horizon_s", "dv_max_km_s", "r_min_km", "max_revs",
            "chaser", "target", "optimizer"}
ORBIT_KEYS = {"coe_deg", "state", "case"}
OPTIMIZER_KEYS = {"population", "generations", "seed", "refine_top", "refine_steps", "memetic_steps", "chunk"}
OPTIMIZER_DEFAULTS = {"population": 4096, "generations": 600, "seed": 0, "refine_top": 32, "refine_steps": 2000,
                      "memetic_steps": 100,
                      "chunk": 20}

# The HOMA paper, Sec. 5.3, Table 1 (see ../shared/REFERENCES.md): 8 impulses, final time <= 131,700 s.
# The paper gives no impulse limit; 1.0 km/s is this project's default.
TABLE1 = {
    "name": "HOMA Table 1 rendezvous",
    "epoch": "2024-01-01T00:00:00Z",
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


def _orbit_state(where: str, spec, mu: float) -> np.ndarray:
    if not isinstance(spec, dict):
        raise ValueError(f"[{where}] must be a table with one of: {', '.join(sorted(ORBIT_KEYS))}")
    _check_keys(f"[{where}]", spec, ORBIT_KEYS)
    if len(spec) != 1:
        raise ValueError(f"[{where}] needs exactly one of {', '.join(sorted(ORBIT_KEYS))}, got {sorted(spec) or 'none'}")
    (kind, value), = spec.items()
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


def scenario_from_dict(d: dict) -> tuple[RendezvousProblem, dict]:
    """(problem, optimizer settings) from a scenario dictionary (the TOML file's content)."""
    _check_keys("scenario", d, TOP_KEYS)
    for part in ("chaser", "target"):
        if part not in d:
            raise ValueError(f"scenario: missing [{part}] table")
    central = lookup_body(d.get("central", "earth"))
    epoch = str(d.get("epoch", "2024-01-01T00:00:00Z"))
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
    problem = RendezvousProblem(_orbit_state("chaser", d["chaser"], central.mu),
                                _orbit_state("target", d["target"], central.mu), epoch=epoch, central=central,
                                name=str(d.get("name", "rendezvous")), **kwargs)
    return problem, opt


def load_scenario(path: str | Path | None) -> tuple[RendezvousProblem, dict]:
    """Read a TOML scenario; None gives the built-in HOMA Table 1 case."""
    if path is None:
        return scenario_from_dict(TABLE1)
    path = Path(path)
    if not path.exists():
        raise ValueError(f"scenario file {path} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"scenario file {path} is not valid TOML: {exc}") from None
    return scenario_from_dict(data)
