"""Satellites from TLE/OMM sources and their SGP4 propagation (python-sgp4's C++ `SatrecArray`).

Times are minutes, as in SGP4: since each satellite's own TLE epoch (`since=None`, the SGP4 convention
and Vallado's verification) or since one common UTC epoch for the whole catalogue (`since="2024-...Z"`),
which is one vectorised call for all satellites. Positions are km and velocities km/s in TEME; `states`
turns them into GCRF or ITRF states (..., 6) for the JAX core.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from sgp4.api import WGS72, WGS72OLD, WGS84, Satrec, SatrecArray

from ..constants import EARTH
from ..elements import rv_to_coe
from ..time import parse_epoch
from .tle import TLE, TLEError, parse_tle, read_tle_text
from .teme import teme_to_gcrf, teme_to_itrf

GRAVITY_MODELS = {"wgs72": WGS72, "wgs72old": WGS72OLD, "wgs84": WGS84}
# Error codes of Vallado's SGP4 (sgp4unit.cpp); 5 is no longer produced by the C++ version.
ERROR_MESSAGES = {
    1: "mean eccentricity is outside 0 <= e < 1",
    2: "mean motion is negative",
    3: "perturbed eccentricity is outside 0 <= e <= 1",
    4: "semi-latus rectum is negative",
    5: "epoch elements are sub-orbital",
    6: "the satellite has decayed",
}
_XPDOTP = 1440.0 / (2.0 * np.pi)  # rev/day -> rad/min
_JD_1949_DEC_31 = 2433281.5


class SGP4Error(RuntimeError):
    """SGP4 failed for some satellites and times; `codes` is the (satellites, times) error array."""

    def __init__(self, message: str, codes: np.ndarray):
        super().__init__(message)
        self.codes = codes


def satrec_from_tle(tle: TLE, gravity: str = "wgs72") -> Satrec:
    """Initialise SGP4 from the record's fields (the same unit conversions as Vallado's twoline2rv)."""
    jd1, jd2 = tle.epoch_jd()
    sat = Satrec()
    sat.sgp4init(GRAVITY_MODELS[gravity], "i", tle.satnum, (jd1 + jd2) - _JD_1949_DEC_31, tle.bstar,
                 tle.mean_motion_dot / (_XPDOTP * 1440.0), tle.mean_motion_ddot / (_XPDOTP * 1440.0 * 1440.0),
                 tle.eccentricity, np.radians(tle.argp_deg), np.radians(tle.inclination_deg),
                 np.radians(tle.mean_anomaly_deg), tle.mean_motion_rev_day / _XPDOTP, np.radians(tle.raan_deg))
    sat.jdsatepoch, sat.jdsatepochF = jd1, jd2  # keep the two-part epoch (sgp4init splits a single float)
    sat.classification, sat.intldesg = tle.classification, tle.intl_designator
    sat.ephtype, sat.elnum, sat.revnum = tle.ephemeris_type, tle.element_number, tle.rev_number
    return sat


class Satellites:
    """An ordered set of element sets with their SGP4 records; `rejected` lists entries that were skipped."""

    def __init__(self, tles, *, rejected=(), gravity: str = "wgs72"):
        if gravity not in GRAVITY_MODELS:
            raise ValueError(f"gravity must be one of {', '.join(GRAVITY_MODELS)}, not {gravity!r}")
        self.tles: list[TLE] = list(tles)
        self.rejected: list[TLEError] = list(rejected)
        self.gravity = gravity
        self.satrecs = [satrec_from_tle(t, gravity) for t in self.tles]
        self._array = None

    def __len__(self):
        return len(self.tles)

    def __getitem__(self, key) -> "Satellites":
        """A subset by position: an int or a slice."""
        if isinstance(key, (int, np.integer)):
            return Satellites([self.tles[key]], gravity=self.gravity)
        if isinstance(key, slice):
            return Satellites(self.tles[key], gravity=self.gravity)
        raise TypeError(f"index Satellites by position (int or slice); use .find({key!r}) for names and numbers")

    def find(self, key) -> "Satellites":
        """The satellites with this name or catalogue number."""
        matches = [t for t in self.tles if key in (t.name, t.satnum, str(t.satnum))]
        if not matches:
            raise KeyError(f"no satellite named or numbered {key!r} among {len(self)}")
        return Satellites(matches, gravity=self.gravity)

    def __repr__(self):
        return f"Satellites({len(self)} element sets, {len(self.rejected)} rejected)"

    @property
    def names(self):
        return [t.name for t in self.tles]

    @property
    def satnums(self):
        return np.array([t.satnum for t in self.tles])

    def epochs_jd(self) -> tuple[np.ndarray, np.ndarray]:
        """Each satellite's epoch as two-part UTC Julian dates, as SGP4 holds them."""
        return (np.array([s.jdsatepoch for s in self.satrecs]), np.array([s.jdsatepochF for s in self.satrecs]))

    def array(self) -> SatrecArray:
        if self._array is None:
            self._array = SatrecArray(self.satrecs)
        return self._array


def load(source, line2: str | None = None, *, name: str = "", verify_checksum: bool = True,
         on_error: str = "raise", gravity: str = "wgs72", strict: bool = False) -> Satellites:
    """Satellites from a TLE file (two- or three-line), an OMM file (.xml, .json, .csv), TLE text, one TLE
    given as two strings (`load(line1, line2)`), or TLE records.

    on_error="skip" keeps reading past bad entries and lists them in `.rejected` (with a warning);
    the default raises the first error, which names the file, line and field. Notes after a TLE line's
    column 69 are ignored with a warning (each TLE keeps its own in `.trailing`); strict=True refuses them."""
    if on_error not in ("raise", "skip"):
        raise ValueError(f"on_error must be 'raise' or 'skip', not {on_error!r}")
    if line2 is not None:
        records = [parse_tle(source, line2, name, verify_checksum=verify_checksum, strict=strict)]
        _warn_of_trailing(records)
        return Satellites(records, gravity=gravity)
    if isinstance(source, TLE):
        return Satellites([source], gravity=gravity)
    if isinstance(source, (list, tuple)) and all(isinstance(t, TLE) for t in source):
        return Satellites(source, gravity=gravity)
    if isinstance(source, str) and ("\n" in source or source.startswith("1 ")):
        records, errors = read_tle_text(source, verify_checksum=verify_checksum, on_error=on_error, strict=strict)
    else:
        path = Path(source)
        if not path.is_file():
            raise FileNotFoundError(f"no TLE or OMM file at {str(path)!r}")
        if path.suffix.lower() in (".xml", ".json", ".csv"):
            from .omm import read_omm

            records, errors = read_omm(path, on_error=on_error)
        else:
            records, errors = read_tle_text(path.read_text(errors="replace"), source=str(path),
                                            verify_checksum=verify_checksum, on_error=on_error, strict=strict)
    if errors:
        warnings.warn(f"skipped {len(errors)} bad entries (see .rejected); first: {errors[0]}", stacklevel=2)
    _warn_of_trailing(records)
    if not records and not errors:
        raise TLEError("no element sets found", source=str(source)[:80])
    return Satellites(records, rejected=errors, gravity=gravity)


def _warn_of_trailing(records) -> None:
    noted = [t for t in records if any(t.trailing)]
    if noted:
        first = next(n for n in noted[0].trailing if n)
        warnings.warn(f"ignored notes after column 69 in {len(noted)} element set(s) (see each TLE's .trailing; "
                      f"strict=True refuses them); first: {first!r}", stacklevel=3)


def _as_satellites(sats) -> Satellites:
    if isinstance(sats, Satellites):
        return sats
    return load(sats)


def propagate_with_codes(sats, minutes, *, since=None):
    """SGP4 positions (km), velocities (km/s) in TEME and error codes, shapes (n_sat, n_times, 3|3|-).

    `minutes` (scalar or 1-D): since each satellite's epoch (since=None) or since the UTC epoch `since`."""
    sats = _as_satellites(sats)
    minutes = np.atleast_1d(np.asarray(minutes, dtype=float))
    if minutes.ndim != 1:
        raise ValueError(f"minutes must be a scalar or a 1-D array, got shape {minutes.shape}")
    if not np.all(np.isfinite(minutes)):
        raise ValueError("minutes must be finite")
    # Whole days go to the first part of the Julian date so that the time since epoch keeps its
    # precision over years (SGP4 takes the difference of each part separately).
    whole = np.floor(minutes / 1440.0)
    part = (minutes - whole * 1440.0) / 1440.0
    if since is None:
        n, m = len(sats), len(minutes)
        e, r, v = np.empty((n, m), np.uint8), np.empty((n, m, 3)), np.empty((n, m, 3))
        for i, sat in enumerate(sats.satrecs):
            e[i], r[i], v[i] = sat.sgp4_array(sat.jdsatepoch + whole, sat.jdsatepochF + part)
    else:
        jd1, jd2 = parse_epoch(since)
        e, r, v = sats.array().sgp4(jd1 + whole, jd2 + part)
    return r, v, e


def _error_summary(sats: Satellites, minutes, codes) -> str:
    bad = np.flatnonzero(codes.any(axis=1))
    parts = []
    for i in bad[:5]:
        j = int(np.argmax(codes[i] != 0))
        t = sats.tles[i]
        label = f"{t.satnum}" + (f" ({t.name})" if t.name else "")
        parts.append(f"satellite {label}: error {codes[i, j]}, {ERROR_MESSAGES.get(int(codes[i, j]), 'unknown')}, "
                     f"from {minutes[j]:g} min")
    more = f"; and {len(bad) - 5} more satellites" if len(bad) > 5 else ""
    return "SGP4 failed for " + "; ".join(parts) + more + (". Pass on_error='nan' to get NaN there, or call "
                                                           "propagate_with_codes for the codes.")


def propagate(sats, minutes, *, since=None, on_error: str = "raise"):
    """SGP4 TEME positions (km) and velocities (km/s), each (n_sat, n_times, 3).

    on_error="raise" (default) raises SGP4Error naming each failing satellite, its error code and the
    first time; on_error="nan" puts NaN where SGP4 failed (the codes: `propagate_with_codes`)."""
    if on_error not in ("raise", "nan"):
        raise ValueError(f"on_error must be 'raise' or 'nan', not {on_error!r}")
    sats = _as_satellites(sats)
    r, v, e = propagate_with_codes(sats, minutes, since=since)
    failed = e != 0
    if failed.any():
        if on_error == "raise":
            raise SGP4Error(_error_summary(sats, np.atleast_1d(np.asarray(minutes, float)), e), e)
        r[failed], v[failed] = np.nan, np.nan
    return r, v


def absolute_times(sats: Satellites, minutes, since=None):
    """UTC two-part Julian dates of the propagation times: (n_sat, n_times), or (1, n_times) when all
    satellites share the times (`since` given), which broadcasts against (n_sat, n_times)."""
    minutes = np.atleast_1d(np.asarray(minutes, float))
    jd1, jd2 = sats.epochs_jd() if since is None else (np.array([v]) for v in parse_epoch(since))
    shape = (len(jd1), len(minutes))
    return np.broadcast_to(jd1[:, None], shape), np.broadcast_to(jd2[:, None] + minutes / 1440.0, shape)


def states(sats, minutes, *, since=None, frame: str = "gcrf", on_error: str = "raise", **eop):
    """States (n_sat, n_times, 6) [km, km/s] in frame "teme", "gcrf" or "itrf", ready for the JAX core.

    For "itrf", Earth orientation values may be given as dut1_s, xp_arcsec, yp_arcsec (see teme.py)."""
    if frame not in ("teme", "gcrf", "itrf"):
        raise ValueError(f"frame must be 'teme', 'gcrf' or 'itrf', not {frame!r}")
    sats = _as_satellites(sats)
    r, v = propagate(sats, minutes, since=since, on_error=on_error)
    if frame == "gcrf":
        r, v = teme_to_gcrf(r, v, *absolute_times(sats, minutes, since))
    elif frame == "itrf":
        r, v = teme_to_itrf(r, v, *absolute_times(sats, minutes, since), **eop)
    return np.concatenate([r, v], axis=-1)


def osculating_elements(sats, minutes, *, since=None, frame: str = "gcrf", mu: float | None = None,
                        on_error: str = "raise"):
    """Osculating classical elements (n_sat, n_times, 6) [a km, e, i, raan, argp, nu rad] of SGP4 states.

    `mu` defaults to the Earth's (EGM96/WGS-84, as STK and the HOMA paper use for osculating elements)."""
    x = states(sats, minutes, since=since, frame=frame, on_error=on_error)
    return np.asarray(rv_to_coe(x, EARTH.mu if mu is None else mu))
