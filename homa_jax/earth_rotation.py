"""Precise GCRF <-> ITRF (IAU 2006/2000A, CIO based) with IERS Earth orientation data, usable inside jit.

    R(t) = W(t) R3(ERA(UT1(t))) Q(t),  r_ITRF = R r_GCRF     (IERS Conventions 2010, ch. 5)

Q (GCRS -> CIRS: precession-nutation, frame bias, s) and W (polar motion with s') vary slowly; they are
computed at the edge by ERFA (`erfa.c2i06a`, `erfa.pom00`) on a grid of 1/32 day over the span of
interest and interpolated linearly inside jit (error < 0.01 mas). The Earth rotation angle, which turns
360 degrees a day, is evaluated exactly inside jit from UT1 = UTC + (UT1 - UTC)(t), with UT1 - UTC
interpolated from the same grid. Earth orientation (x_p, y_p, UT1 - UTC) comes from IERS finals2000A
(Bulletin A, observed and predicted) as shipped by the astropy-iers-data package, interpolated linearly
in UT1 - TAI so that leap seconds do not smear. Celestial pole offsets dX, dY (< 0.5 mas) and the
sub-daily tidal EOP terms (< 0.1 mas) are left out.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache, partial
from importlib.resources import files

import erfa
import jax
import jax.numpy as jnp
import numpy as np

from .constants import ARCSEC_RAD, MJD_ZERO_JD, SECONDS_PER_DAY
from .frames import rot3
from .time import earth_rotation_angle, parse_epoch, tai_minus_utc, utc_to_tt

GRID_DAYS = 1.0 / 32.0


@lru_cache(maxsize=None)
def iers_finals(path=None):
    """(mjd, xp_arcsec, yp_arcsec, ut1_utc_s) of IERS finals2000A Bulletin A (default: astropy-iers-data)."""
    if path is None:
        path = files("astropy_iers_data") / "data" / "finals2000A.all"
    rows = []
    with open(path) as f:
        for line in f:
            if len(line) < 68 or not line[58:68].strip() or not line[18:27].strip():
                continue
            rows.append((float(line[7:15]), float(line[18:27]), float(line[37:46]), float(line[58:68])))
    if not rows:
        raise ValueError(f"no Earth orientation rows in {path}")
    return tuple(np.array(c) for c in zip(*rows))


@lru_cache(maxsize=None)
def _ut1_minus_tai_table():
    mjd, _, _, dut1 = iers_finals()
    return dut1 - tai_minus_utc(mjd + MJD_ZERO_JD)


def eop(jd_utc1, jd_utc2):
    """(xp_arcsec, yp_arcsec, ut1_utc_s) at UTC Julian dates; a clear error outside the table's days."""
    mjd_tab, xp, yp, dut1 = iers_finals()
    mjd = (np.asarray(jd_utc1) - MJD_ZERO_JD) + np.asarray(jd_utc2)
    if np.any(mjd < mjd_tab[0]) or np.any(mjd > mjd_tab[-1]):
        raise ValueError(f"Earth orientation data covers MJD {mjd_tab[0]:.0f} ... {mjd_tab[-1]:.0f} (UTC); "
                         f"asked for {mjd.min():.2f} ... {mjd.max():.2f}; update astropy-iers-data")
    # UT1 - TAI is continuous across leap seconds; UT1 - UTC jumps by 1 s
    ut1_tai = np.interp(mjd, mjd_tab, _ut1_minus_tai_table())
    dat = tai_minus_utc(np.asarray(jd_utc1) + np.asarray(jd_utc2))
    return np.interp(mjd, mjd_tab, xp), np.interp(mjd, mjd_tab, yp), ut1_tai + dat


def gcrf_to_itrf_matrix_erfa(jd_utc1, jd_utc2):
    """(..., 3, 3) GCRF -> ITRF by ERFA's c2t06a with IERS EOP: the reference that `EarthRotation` follows."""
    xp, yp, dut1 = eop(jd_utc1, jd_utc2)
    tt = utc_to_tt(jd_utc1, jd_utc2)
    return erfa.c2t06a(tt[0], tt[1], jd_utc1, np.asarray(jd_utc2) + dut1 / SECONDS_PER_DAY, xp * ARCSEC_RAD,
                       yp * ARCSEC_RAD)


@partial(jax.tree_util.register_dataclass, data_fields=["epoch", "q", "w", "dut1_s"], meta_fields=["t0_s", "step_s"])
@dataclass(frozen=True, eq=False)
class EarthRotation:
    """Tables of Q, W and UT1 - UTC from `start_s` to `stop_s` seconds after a UTC epoch (see module doc).

    `matrix(t_s)` works inside jit, for t_s of any shape; times outside the tables are clamped to them
    (build the tables over the whole propagation span)."""
    epoch: tuple[float, float]
    t0_s: float
    step_s: float
    q: np.ndarray        # (K, 3, 3)
    w: np.ndarray        # (K, 3, 3)
    dut1_s: np.ndarray   # (K,)

    @classmethod
    def build(cls, epoch, start_s: float = -86400.0, stop_s: float = 30 * 86400.0) -> "EarthRotation":
        jd1, jd2 = parse_epoch(epoch)
        if not stop_s > start_s:
            raise ValueError(f"stop_s ({stop_s}) must be after start_s ({start_s})")
        step = GRID_DAYS * SECONDS_PER_DAY
        t = start_s + step * np.arange(int(np.ceil((stop_s - start_s) / step)) + 2)
        utc2 = jd2 + t / SECONDS_PER_DAY
        xp, yp, dut1 = eop(np.full_like(t, jd1), utc2)
        tt = utc_to_tt(np.full_like(t, jd1), utc2)
        q = erfa.c2i06a(*tt)
        w = erfa.pom00(xp * ARCSEC_RAD, yp * ARCSEC_RAD, erfa.sp00(*tt))
        return cls((float(jd1), float(jd2)), float(t[0]), float(step), q, w, dut1)

    def _interp(self, table, t_s):
        u = (t_s - self.t0_s) / self.step_s
        k = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, table.shape[0] - 2)
        f = jnp.clip(u - k, 0.0, 1.0)
        tab = jnp.asarray(table)
        f = f.reshape(f.shape + (1,) * (tab.ndim - 1))
        return tab[k] * (1.0 - f) + tab[k + 1] * f

    def matrix(self, t_s):
        """(..., 3, 3) rotation GCRF -> ITRF at t_s seconds after the epoch."""
        t_s = jnp.asarray(t_s, jnp.float64)
        jd1, jd2 = self.epoch
        dut1 = self._interp(self.dut1_s, t_s)
        # ERA from UT1 in two parts: the epoch's day exactly, the rest as a day fraction
        era = earth_rotation_angle(jd1, jd2 + (t_s + dut1) / SECONDS_PER_DAY)
        return self._interp(self.w, t_s) @ rot3(era) @ self._interp(self.q, t_s)
