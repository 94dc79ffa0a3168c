"""SGP4's TEME frame -> GCRF and ITRF, with the IAU models of ERFA (pyerfa), at the NumPy edge.

TEME (true equator, mean equinox) is tied to the Earth by the 1982 Greenwich mean sidereal time:
r_PEF = R3(GMST82(UT1)) r_TEME (Vallado et al. 2006, AIAA 2006-6753, Sec. 2). Taking PEF as the
terrestrial intermediate frame of IAU 2006/2000A,

    r_GCRF = C^T R3(GMST82 - ERA) r_TEME,        C = GCRS -> CIRS matrix (erfa.c2i06a),

in which the Earth's rotation cancels: GMST82 - ERA drifts by 0.13 arcsec per day (the precession in
right ascension), so UT1 - UTC (|dUT1| < 0.9 s) moves the result by microarcseconds and no Earth
orientation data is needed.
The rotation varies smoothly (the shortest nutation term above 0.1 mas has a period of 5.6 days), so for
many distinct times it is evaluated on a grid of 1/32 day and interpolated linearly (error 0.005 mas,
0.15 mm in LEO, under 1 mm at GEO).

TEME -> ITRF does depend on UT1 and polar motion; give `dut1_s`, `xp_arcsec`, `yp_arcsec` from IERS
Bulletin A for the precise frame. Without them (UT1 = UTC, pole at the CIO) positions on the Earth are off
by up to 0.9 s of rotation (about 420 m at the equator for LEO) and about 15 m for polar motion.
"""
from __future__ import annotations

import erfa
import numpy as np

from ..constants import ARCSEC_RAD, EARTH_ROTATION_TEME_RAD_S
from ..time import utc_to_tt

_GRID_DAYS = 1.0 / 32.0
_EXACT_LIMIT = 4096  # up to this many distinct times the rotation is computed at each one


def _rot3(angle):
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(angle), np.ones_like(angle)
    return np.stack([np.stack([c, s, z], -1), np.stack([-s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _teme_to_gcrf_exact(jd1, jd2):
    tt1, tt2 = utc_to_tt(jd1, jd2)
    c = erfa.c2i06a(tt1, tt2)
    g = np.remainder(erfa.gmst82(jd1, jd2) - erfa.era00(jd1, jd2) + np.pi, 2 * np.pi) - np.pi
    return np.swapaxes(c, -1, -2) @ _rot3(g)


def teme_to_gcrf_matrix(jd_utc1, jd_utc2) -> np.ndarray:
    """(..., 3, 3) rotation with r_GCRF = M @ r_TEME at UTC two-part Julian dates (broadcast)."""
    jd1, jd2 = np.broadcast_arrays(np.asarray(jd_utc1, float), np.asarray(jd_utc2, float))
    day = jd1 + jd2
    if day.size <= _EXACT_LIMIT:
        return _teme_to_gcrf_exact(jd1, jd2)
    # split once so the grid stays in two-part form; interpolate each matrix element linearly
    origin = np.floor(day.min()) - 0.5
    t = (jd1 - origin) + jd2
    grid = np.arange(0.0, t.max() + 2 * _GRID_DAYS, _GRID_DAYS)
    m = _teme_to_gcrf_exact(np.full_like(grid, origin), grid).reshape(len(grid), 9)
    k = np.clip(np.floor(t / _GRID_DAYS).astype(np.int64), 0, len(grid) - 2)
    w = (t / _GRID_DAYS - k)[..., None]
    out = m[k] * (1.0 - w) + m[k + 1] * w
    return out.reshape(day.shape + (3, 3))


def teme_to_gcrf(r_teme_km, v_teme_km_s, jd_utc1, jd_utc2):
    """GCRF position (km) and velocity (km/s) from TEME ones at UTC two-part Julian dates."""
    m = teme_to_gcrf_matrix(jd_utc1, jd_utc2)
    return np.einsum("...ij,...j->...i", m, r_teme_km), np.einsum("...ij,...j->...i", m, v_teme_km_s)


def teme_to_itrf(r_teme_km, v_teme_km_s, jd_utc1, jd_utc2, *, dut1_s=0.0, xp_arcsec=0.0, yp_arcsec=0.0):
    """ITRF position (km) and velocity (km/s): r = W R3(GMST82) r_TEME, v = W (R3 v_TEME - omega x r_PEF)."""
    jd1, jd2 = np.asarray(jd_utc1, float), np.asarray(jd_utc2, float) + np.asarray(dut1_s) / 86400.0
    to_pef = _rot3(erfa.gmst82(jd1, jd2))
    r_pef = np.einsum("...ij,...j->...i", to_pef, r_teme_km)
    v_pef = np.einsum("...ij,...j->...i", to_pef, v_teme_km_s)
    v_pef = v_pef - np.cross([0.0, 0.0, EARTH_ROTATION_TEME_RAD_S], r_pef)
    sp = erfa.sp00(*utc_to_tt(jd_utc1, jd_utc2))
    w = erfa.pom00(np.asarray(xp_arcsec) * ARCSEC_RAD, np.asarray(yp_arcsec) * ARCSEC_RAD, sp)
    return np.einsum("...ij,...j->...i", w, r_pef), np.einsum("...ij,...j->...i", w, v_pef)
