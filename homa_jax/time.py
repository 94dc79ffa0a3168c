"""Epochs as two-part Julian dates (UTC and TT), leap seconds and sidereal time.

An epoch is parsed at the edge (`parse_epoch`) into a UTC two-part Julian date `(jd1, jd2)`: jd1 holds
the day (ending in .5), jd2 the fraction, so that float64 keeps microseconds. Times inside homa_jax are
elapsed SI seconds from the epoch; TT = TT(epoch) + t. UT1 is taken equal to UTC (|UT1 - UTC| < 0.9 s,
at most 13.5 arcsec of Earth rotation); Earth orientation data arrive with the precise frames.
"""
from __future__ import annotations

import datetime as _dt
import re

import jax
import jax.numpy as jnp
import numpy as np

from .constants import ARCSEC_RAD, DAYS_PER_JULIAN_CENTURY, J2000_JD, SECONDS_PER_DAY

TT_MINUS_TAI_S = 32.184  # IAU 1991 Resolution A4
DEFAULT_EPOCH = "2024-01-01T00:00:00Z"  # t = 0 wherever a user gives no epoch

# TAI - UTC (s) from each date (UTC, 0h) on: IERS Bulletin C (leap seconds since 1972; none after 2017).
_LEAP_DATES = [
    (1972, 1, 1, 10), (1972, 7, 1, 11), (1973, 1, 1, 12), (1974, 1, 1, 13), (1975, 1, 1, 14), (1976, 1, 1, 15),
    (1977, 1, 1, 16), (1978, 1, 1, 17), (1979, 1, 1, 18), (1980, 1, 1, 19), (1981, 7, 1, 20), (1982, 7, 1, 21),
    (1983, 7, 1, 22), (1985, 7, 1, 23), (1988, 1, 1, 24), (1990, 1, 1, 25), (1991, 1, 1, 26), (1992, 7, 1, 27),
    (1993, 7, 1, 28), (1994, 7, 1, 29), (1996, 1, 1, 30), (1997, 7, 1, 31), (1999, 1, 1, 32), (2006, 1, 1, 33),
    (2009, 1, 1, 34), (2012, 7, 1, 35), (2015, 7, 1, 36), (2017, 1, 1, 37),
]


def calendar_to_jd(year, month, day, hour=0, minute=0, second=0.0):
    """Two-part Julian date (jd1 = midnight, jd2 = fraction of day) of a Gregorian calendar date."""
    a = (14 - month) // 12
    y = year + 4800 - a
    m = month + 12 * a - 3
    jdn = day + (153 * m + 2) // 5 + 365 * y + y // 4 - y // 100 + y // 400 - 32045  # Fliegel & Van Flandern
    return float(jdn) - 0.5, (hour * 3600.0 + minute * 60.0 + second) / SECONDS_PER_DAY


_LEAP_JD = np.array([calendar_to_jd(y, m, d)[0] for y, m, d, _ in _LEAP_DATES])
_LEAP_S = np.array([s for *_, s in _LEAP_DATES], dtype=float)

_ISO = re.compile(r"^\s*(\d{4})-(\d{2})-(\d{2})(?:[T ](\d{2}):(\d{2})(?::(\d{2}(?:\.\d*)?))?)?\s*(Z|UTC|\+00:00)?\s*$")


def parse_epoch(epoch) -> tuple[float, float]:
    """UTC two-part Julian date from an ISO 8601 string ("2024-01-01T00:00:00Z"), a datetime, or (jd1, jd2).

    Raises ValueError naming the problem: malformed text, impossible date, a non-UTC offset, pre-1972."""
    if isinstance(epoch, tuple) and len(epoch) == 2:
        jd1, jd2 = float(epoch[0]), float(epoch[1])
    elif isinstance(epoch, _dt.datetime):
        if epoch.tzinfo is not None and epoch.utcoffset() != _dt.timedelta(0):
            epoch = epoch.astimezone(_dt.timezone.utc)
        jd1, jd2 = calendar_to_jd(epoch.year, epoch.month, epoch.day, epoch.hour, epoch.minute,
                                  epoch.second + epoch.microsecond * 1e-6)
    elif isinstance(epoch, str):
        m = _ISO.match(epoch)
        if not m:
            raise ValueError(f"epoch {epoch!r} is not an ISO 8601 UTC time like '2024-01-01T00:00:00Z'")
        y, mo, d, hh, mm = (int(g) if g else 0 for g in m.groups()[:5])
        ss = float(m.group(6) or 0.0)
        try:
            _dt.date(y, mo, d)
        except ValueError as exc:
            raise ValueError(f"epoch {epoch!r}: {exc}") from None
        if hh > 23 or mm > 59 or ss >= 61:
            raise ValueError(f"epoch {epoch!r}: time of day out of range")
        jd1, jd2 = calendar_to_jd(y, mo, d, hh, mm, ss)
    else:
        raise TypeError(f"epoch must be an ISO string, a datetime or (jd1, jd2), got {type(epoch).__name__}")
    if not (np.isfinite(jd1) and np.isfinite(jd2)):
        raise ValueError(f"epoch {epoch!r} is not finite")
    if jd1 + jd2 < _LEAP_JD[0]:
        raise ValueError(f"epoch {epoch!r} is before 1972-01-01, where UTC had no whole-second leap table")
    return jd1, jd2


def tai_minus_utc(jd_utc):
    """TAI - UTC in seconds at a UTC Julian date (any shape); NumPy in, NumPy out, and it works inside jit."""
    xp = jnp if isinstance(jd_utc, jax.Array) else np
    idx = xp.searchsorted(_LEAP_JD, xp.asarray(jd_utc), side="right") - 1
    return xp.asarray(_LEAP_S)[xp.clip(idx, 0, len(_LEAP_S) - 1)]


def utc_to_tt(jd1, jd2):
    """TT two-part Julian date from UTC (this package's UTC dates: a leap-second day is not stretched)."""
    return jd1, jd2 + (tai_minus_utc(jd1 + jd2) + TT_MINUS_TAI_S) / SECONDS_PER_DAY


def epoch_times(epoch, t_s):
    """(UT1 ~ UTC, TT) as two-part Julian dates at `t_s` elapsed SI seconds after a UTC `epoch`.

    `epoch` is an already parsed (jd1, jd2); t_s may be traced."""
    jd1, jd2 = epoch
    tt1, tt2 = utc_to_tt(jd1, jd2)
    offset0 = (tai_minus_utc(jd1 + jd2) + TT_MINUS_TAI_S) / SECONDS_PER_DAY
    tt2 = tt2 + jnp.asarray(t_s, jnp.float64) / SECONDS_PER_DAY
    # UTC = TT - 32.184 s - (TAI - UTC); the table is looked up at TT minus the epoch's offset, which is
    # the UTC date itself except within a few seconds after a leap second.
    utc2 = tt2 - (tai_minus_utc(tt1 + tt2 - offset0) + TT_MINUS_TAI_S) / SECONDS_PER_DAY
    return (tt1, utc2), (tt1, tt2)


def earth_rotation_angle(ut1_1, ut1_2):
    """Earth rotation angle (rad), IAU 2000 (Capitaine et al. 2000; IERS Conventions 2010 eq. 5.15)."""
    d1, d2 = ut1_1, ut1_2
    du = (d1 - J2000_JD) + d2
    frac = jnp.mod(d1, 1.0) + jnp.mod(d2, 1.0)
    return jnp.mod(2 * jnp.pi * (frac + 0.7790572732640 + 0.00273781191135448 * du), 2 * jnp.pi)


def julian_centuries(tt, t_s=0.0):
    """Julian centuries TT from J2000 at t_s seconds after the TT two-part Julian date tt (may be traced)."""
    return ((tt[0] - J2000_JD) + tt[1] + jnp.asarray(t_s) / SECONDS_PER_DAY) / DAYS_PER_JULIAN_CENTURY


def gmst(ut1, tt):
    """Greenwich mean sidereal time (rad), IAU 2006 (Capitaine et al. 2003; IERS Conventions 2010 eq. 5.32).

    ut1, tt: two-part Julian dates."""
    t = julian_centuries(tt)
    poly_arcsec = 0.014506 + t * (4612.156534 + t * (1.3915817 + t * (-0.00000044 + t * (-0.000029956 + t * -0.0000000368))))
    return jnp.mod(earth_rotation_angle(*ut1) + poly_arcsec * ARCSEC_RAD, 2 * jnp.pi)
