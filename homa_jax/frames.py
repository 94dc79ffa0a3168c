"""Reference frames: inertial (GCRF) -> Earth-fixed (ITRF) -> geodetic latitude, longitude, altitude.

This first model rotates GCRF to ITRF by IAU 1976 precession (Lieske et al. 1977) and the IAU 2006
Greenwich mean sidereal time, with UT1 = UTC; it leaves out nutation (< 18"), frame bias, polar motion
and UT1 - UTC, so positions on the Earth are good to about 25 arcsec (under 1 km on the ground), which is
what ground tracks and mission plots need. The precise IAU 2006/2000A chain with Earth orientation data
belongs with the high-precision force models and will sit behind the same functions.
"""
from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._array import f64, is_concrete
from .constants import ARCSEC_RAD, EARTH, Body
from .time import epoch_times, gmst, julian_centuries, parse_epoch


def rot1(angle):
    c, s, o, z = jnp.cos(angle), jnp.sin(angle), jnp.ones_like(angle), jnp.zeros_like(angle)
    return jnp.stack([jnp.stack([o, z, z], -1), jnp.stack([z, c, s], -1), jnp.stack([z, -s, c], -1)], -2)


def rot2(angle):
    c, s, o, z = jnp.cos(angle), jnp.sin(angle), jnp.ones_like(angle), jnp.zeros_like(angle)
    return jnp.stack([jnp.stack([c, z, -s], -1), jnp.stack([z, o, z], -1), jnp.stack([s, z, c], -1)], -2)


def rot3(angle):
    """Frame rotation about z by `angle` (a vector's coordinates in the rotated frame = rot3 @ v)."""
    c, s, o, z = jnp.cos(angle), jnp.sin(angle), jnp.ones_like(angle), jnp.zeros_like(angle)
    return jnp.stack([jnp.stack([c, s, z], -1), jnp.stack([-s, c, z], -1), jnp.stack([z, z, o], -1)], -2)


def precession_iau1976(tt):
    """Precession matrix J2000 mean equator -> mean equator of date (Lieske et al. 1977, A&A 58)."""
    t = julian_centuries(tt)
    zeta = (2306.2181 + (0.30188 + 0.017998 * t) * t) * t * ARCSEC_RAD
    z = (2306.2181 + (1.09468 + 0.018203 * t) * t) * t * ARCSEC_RAD
    theta = (2004.3109 + (-0.42665 - 0.041833 * t) * t) * t * ARCSEC_RAD
    return rot3(-z) @ rot2(theta) @ rot3(-zeta)


def gcrf_to_itrf_matrix(epoch, t_s):
    """(..., 3, 3) rotation GCRF -> ITRF at `t_s` seconds after `epoch` (see module doc for accuracy)."""
    ut1, tt = epoch_times(parse_epoch(epoch) if not isinstance(epoch, tuple) else epoch, t_s)
    return rot3(gmst(ut1, tt)) @ precession_iau1976(tt)


def gcrf_to_itrf(states, epoch, t_s, body: Body = EARTH):
    """Earth-fixed states from GCRF ones: r' = R r, v' = R v - omega x r' (the rotation of the Earth).

    Args:
        states: GCRF states (..., 6) `[r, v]` (km, km/s).
        epoch: the epoch of t_s = 0 (an ISO 8601 UTC string, or parsed by `time.parse_epoch`).
        t_s: seconds after the epoch (...), broadcast with the states.
        body: the central body, for its rotation rate (default: the Earth).

    Returns:
        ITRF states (..., 6) (km, km/s); the rotation R is `gcrf_to_itrf_matrix` (IAU 1976 precession and
        GMST: arcsecond-level, see the module docstring)."""
    states = f64(states)
    R = gcrf_to_itrf_matrix(epoch, t_s)
    r = jnp.einsum("...ij,...j->...i", R, states[..., :3])
    v = jnp.einsum("...ij,...j->...i", R, states[..., 3:])
    omega = jnp.array([0.0, 0.0, body.rotation_rate])
    return jnp.concatenate([r, v - jnp.cross(omega, r)], axis=-1)


def itrf_to_geodetic(r_itrf, body: Body = EARTH):
    """Geodetic latitude, longitude (rad) and altitude (km) on the body's ellipsoid (WGS-84 for Earth).

    Fixed-point iteration on tan(lat) = (z + e^2 N sin lat) / p, which gains a factor e^2 per step;
    8 steps reach sub-micrometre from LEO to beyond GEO, poles included."""
    r = f64(r_itrf)
    a, f = body.radius, body.flattening
    e2 = f * (2.0 - f)
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    p = jnp.hypot(x, y)
    lon = jnp.arctan2(y, x)
    lat = jnp.arctan2(z, p * (1.0 - e2))
    for _ in range(8):
        n = a / jnp.sqrt(1.0 - e2 * jnp.sin(lat) ** 2)
        lat = jnp.arctan2(z + e2 * n * jnp.sin(lat), p)
    n = a / jnp.sqrt(1.0 - e2 * jnp.sin(lat) ** 2)
    alt = p * jnp.cos(lat) + (z + e2 * n * jnp.sin(lat)) * jnp.sin(lat) - n
    return lat, lon, alt


def geodetic_to_itrf(lat, lon, alt, body: Body = EARTH):
    """Earth-fixed position (km) of geodetic latitude, longitude (rad) and altitude (km)."""
    lat, lon, alt = f64(lat), f64(lon), f64(alt)
    a, f = body.radius, body.flattening
    e2 = f * (2.0 - f)
    n = a / jnp.sqrt(1.0 - e2 * jnp.sin(lat) ** 2)
    return jnp.stack([(n + alt) * jnp.cos(lat) * jnp.cos(lon), (n + alt) * jnp.cos(lat) * jnp.sin(lon),
                      (n * (1.0 - e2) + alt) * jnp.sin(lat)], axis=-1)


def geodetic(states_gcrf, epoch, ts):
    """Ground track: geodetic latitude (deg), longitude (deg, in [-180, 180)) and altitude (km).

    Args:
        states_gcrf: GCRF states (..., 6) or positions (..., 3) (km).
        epoch: the UTC epoch of ts (ISO 8601 text, or the tuple `hj.time.parse_epoch` returns).
        ts: times (s from the epoch), broadcast against states_gcrf.shape[:-1]; e.g. a trajectory (N, 6)
            with ts (N,).

    Returns:
        latitude (deg), longitude (deg, in [-180, 180)) and altitude above the WGS-84 ellipsoid (km),
        each of the broadcast shape.

    Raises:
        ValueError: an epoch that cannot be read."""
    from .compiled import CHEAP_CHUNK, compiled_call

    epoch = parse_epoch(epoch) if not isinstance(epoch, tuple) else epoch
    # positions only (cut on the host), in chunks of one shape: a report's many calls share one program
    r = np.asarray(states_gcrf, float)[..., :3] if is_concrete(states_gcrf) else states_gcrf
    return compiled_call(_geodetic, f64(r), f64(ts), core_ndims=(1, 0), chunk=CHEAP_CHUNK, epoch=epoch)


def _geodetic(states_gcrf, ts, epoch):
    R = gcrf_to_itrf_matrix(epoch, ts)
    r = jnp.einsum("...ij,...j->...i", R, states_gcrf[..., :3])
    lat, lon, alt = itrf_to_geodetic(r)
    lon_deg = jnp.mod(jnp.degrees(lon) + 180.0, 360.0) - 180.0
    return jnp.degrees(lat), lon_deg, alt
