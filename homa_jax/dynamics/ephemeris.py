"""Geocentric Sun and Moon positions for the third-body and radiation-pressure terms, usable inside jit.

`BodyTable.build` evaluates JPL's DE421 (jplephem with the `de421` package, barycentric ICRF, km; TDB
taken as TT, < 2 ms) at the edge on a grid of 3 hours and interpolates inside jit with cubic Hermite
polynomials from positions and velocities (error < 1 m for the Moon, far less for the Sun).
`analytic_sun` and `analytic_moon` are the low-precision series of Montenbruck & Gill (Satellite
Orbits, 2000, Sec. 3.3.2), good to about 0.1-0.3 deg, for when no ephemeris is installed.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ..constants import ARCSEC_RAD, SECONDS_PER_DAY
from ..time import julian_centuries, parse_epoch, utc_to_tt

STEP_S = 3 * 3600.0
_OBLIQUITY_J2000 = np.radians(23.43929111)  # Montenbruck & Gill eq. 3.41


def _ecliptic_to_equatorial(lon, lat, r):
    x = r * jnp.cos(lat) * jnp.cos(lon)
    y = r * jnp.cos(lat) * jnp.sin(lon)
    z = r * jnp.sin(lat)
    c, s = np.cos(_OBLIQUITY_J2000), np.sin(_OBLIQUITY_J2000)
    return jnp.stack([x, c * y - s * z, s * y + c * z], axis=-1)


def analytic_sun(t_centuries_tt):
    """Geocentric Sun (km, EME2000) at Julian centuries TT from J2000 (Montenbruck & Gill eq. 3.43-3.44)."""
    T = t_centuries_tt
    M = jnp.radians(357.5256 + 35999.049 * T)
    lon = jnp.radians(282.9400) + M + (6892.0 * jnp.sin(M) + 72.0 * jnp.sin(2 * M)) * ARCSEC_RAD  # J2000 equinox
    r = (149.619 - 2.499 * jnp.cos(M) - 0.021 * jnp.cos(2 * M)) * 1e6
    return _ecliptic_to_equatorial(lon, 0.0 * T, r)


def analytic_moon(t_centuries_tt):
    """Geocentric Moon (km, EME2000) at Julian centuries TT from J2000 (Montenbruck & Gill eq. 3.47-3.48)."""
    T = t_centuries_tt
    d = lambda a, b: jnp.radians(a + b * T)  # noqa: E731
    L0, l, lp = d(218.31617, 481267.88088), d(134.96292, 477198.86753), d(357.52543, 35999.04944)
    F, D = d(93.27283, 483202.01873), d(297.85027, 445267.11135)
    s = jnp.sin
    dlon = (22640 * s(l) + 769 * s(2 * l) - 4586 * s(l - 2 * D) + 2370 * s(2 * D) - 668 * s(lp) - 412 * s(2 * F)
            - 212 * s(2 * l - 2 * D) - 206 * s(l + lp - 2 * D) + 192 * s(l + 2 * D) - 165 * s(lp - 2 * D)
            + 148 * s(l - lp) - 125 * s(D) - 110 * s(l + lp) - 55 * s(2 * F - 2 * D))
    lon = L0 + dlon * ARCSEC_RAD - jnp.radians(1.3972) * T  # ... referred to the J2000 equinox
    lat = (18520 * s(F + lon - L0 + jnp.radians(1.3972) * T + (412 * s(2 * F) + 541 * s(lp)) * ARCSEC_RAD)
           - 526 * s(F - 2 * D) + 44 * s(l + F - 2 * D) - 31 * s(-l + F - 2 * D) - 25 * s(-2 * l + F)
           - 23 * s(lp + F - 2 * D) + 21 * s(-l + F) + 11 * s(-lp + F - 2 * D)) * ARCSEC_RAD
    c = jnp.cos
    r = (385000 - 20905 * c(l) - 3699 * c(2 * D - l) - 2956 * c(2 * D) - 570 * c(2 * l) + 246 * c(2 * l - 2 * D)
         - 205 * c(lp - 2 * D) - 171 * c(l + 2 * D) - 152 * c(l + lp - 2 * D))
    return _ecliptic_to_equatorial(lon, lat, r)


PLANETS = ("mercury", "venus", "mars", "jupiter", "saturn", "uranus", "neptune")  # DE421 system barycentres


def de421_geocentric(name: str, jd_tt):
    """Geocentric position (..., 3) km and velocity km/s of 'sun', 'moon' or a planet (its system's
    barycentre, e.g. Jupiter with its moons) from DE421 at TT Julian dates."""
    import de421
    from jplephem import Ephemeris

    eph = Ephemeris(de421)
    jd = np.asarray(jd_tt, float)
    moon_p, moon_v = eph.position_and_velocity("moon", jd)  # geocentric in DE421's layout
    if name == "moon":
        p, v = moon_p, moon_v
    elif name == "sun" or name in PLANETS:  # solar-system barycentric in DE421
        emb_p, emb_v = eph.position_and_velocity("earthmoon", jd)
        body_p, body_v = eph.position_and_velocity(name, jd)
        share = 1.0 / (1.0 + eph.EMRAT)  # Earth = EMB - Moon / (1 + EMRAT)
        p, v = body_p - (emb_p - share * moon_p), body_v - (emb_v - share * moon_v)
    else:
        raise ValueError(f"third body {name!r}: 'sun', 'moon' and {', '.join(PLANETS)} are tabulated")
    return np.moveaxis(p, 0, -1), np.moveaxis(v, 0, -1) / SECONDS_PER_DAY


@partial(jax.tree_util.register_dataclass, data_fields=["r_km", "v_km_s"], meta_fields=["name", "t0_s", "step_s"])
@dataclass(frozen=True, eq=False)
class BodyTable:
    """Geocentric positions/velocities of one body on a grid t0_s + k step_s (seconds from a UTC epoch)."""
    name: str
    t0_s: float
    step_s: float
    r_km: np.ndarray
    v_km_s: np.ndarray

    @classmethod
    def build(cls, name: str, epoch, start_s: float, stop_s: float) -> "BodyTable":
        jd1, jd2 = parse_epoch(epoch)
        t = start_s + STEP_S * np.arange(int(np.ceil((stop_s - start_s) / STEP_S)) + 2)
        tt1, tt2 = utc_to_tt(jd1, jd2)
        r, v = de421_geocentric(name, tt1 + (np.asarray(tt2) + t / SECONDS_PER_DAY))
        return cls(name, float(t[0]), STEP_S, r, v)

    def position(self, t_s):
        """Cubic Hermite interpolation of the position (..., 3) km at t_s (clamped to the table)."""
        u = (jnp.asarray(t_s, jnp.float64) - self.t0_s) / self.step_s
        k = jnp.clip(jnp.floor(u).astype(jnp.int32), 0, self.r_km.shape[0] - 2)
        s = jnp.clip(u - k, 0.0, 1.0)[..., None]
        r, v = jnp.asarray(self.r_km), jnp.asarray(self.v_km_s) * self.step_s
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        return h00 * r[k] + h10 * v[k] + h01 * r[k + 1] + h11 * v[k + 1]


def centuries_tt(epoch, t_s):
    """Julian centuries TT from J2000 at t_s seconds after a UTC epoch (for the analytic series)."""
    return julian_centuries(utc_to_tt(*parse_epoch(epoch)), t_s)


def third_body_acceleration(r_sat, r_body, mu_body):
    """mu_b [ (r_b - r)/|r_b - r|^3 - r_b/|r_b|^3 ]: the body's pull on the satellite less that on the Earth."""
    d = r_body - r_sat
    dn = jnp.sqrt(jnp.sum(d * d, -1, keepdims=True))
    bn = jnp.sqrt(jnp.sum(r_body * r_body, -1, keepdims=True))
    return mu_body * (d / dn**3 - r_body / bn**3)
