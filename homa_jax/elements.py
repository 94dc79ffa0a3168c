"""State vectors <-> classical and modified equinoctial elements, for any central body.

Classical elements `coe = [a, e, i, raan, argp, nu]` (km, -, rad, rad, rad, rad). Ellipses have a > 0,
hyperbolas a < 0 (a = -mu / (2 * energy)); a parabola has no finite a: describe it by equinoctial
elements (semi-latus rectum p) instead.

Conventions where classical angles are undefined (instead of NaN), as in Vallado (Algorithm 9):
  - circular inclined (e < EPS): argp = 0 and nu = argument of latitude u (from the ascending node);
  - elliptic equatorial (sin i < EPS): raan = 0 and argp = true longitude of periapsis;
  - circular equatorial: raan = argp = 0 and nu = true longitude.
For retrograde equatorial orbits (i = pi) the longitudes are measured in the direction of motion, so
`coe_to_rv(rv_to_coe(x))` returns x in every case. Angles come back in [0, 2*pi).

Modified equinoctial elements (Walker, Ireland & Owens 1985, Celest. Mech. 36) `eq = [p, f, g, h, k, L]`:
p = a(1 - e^2), f = e cos(argp + raan), g = e sin(argp + raan), h = tan(i/2) cos raan,
k = tan(i/2) sin raan, L = raan + argp + nu; the prograde set, singular only at i = pi exactly.
"""
from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ._array import check_finite, check_last_axis, check_mu, f64, is_concrete, norm

EPS = 1e-11  # below this e or sin(i), the angle it defines is replaced by the documented convention
TWO_PI = 2.0 * jnp.pi


def _rotation_perifocal_to_inertial(raan, inc, argp):
    """Columns P, Q, W of R3(-raan) R1(-i) R3(-argp), shape (..., 3, 3)."""
    cO, sO, ci, si, cw, sw = jnp.cos(raan), jnp.sin(raan), jnp.cos(inc), jnp.sin(inc), jnp.cos(argp), jnp.sin(argp)
    P = jnp.stack([cO * cw - sO * sw * ci, sO * cw + cO * sw * ci, sw * si], axis=-1)
    Q = jnp.stack([-cO * sw - sO * cw * ci, -sO * sw + cO * cw * ci, cw * si], axis=-1)
    return P, Q


def coe_to_rv(coe, mu):
    """State `[x, y, z, vx, vy, vz]` (km, km/s) from classical elements `[a, e, i, raan, argp, nu]`.

    Args:
        coe: elements (..., 6): a (km, negative for a hyperbola), e, then i, raan, argp and the true
            anomaly nu in radians; any leading shape.
        mu: gravitational parameter (km^3/s^2), positive.

    Returns:
        States (..., 6) in the frame the angles refer to (GCRF for the Earth in homa_jax).

    Raises:
        ValueError: a last axis other than 6, a non-finite value or mu not positive, or an impossible
            set (e < 0, e >= 1 with a > 0, e = 1, a point beyond a hyperbola's asymptote, i outside
            [0, pi]; `validate_coe`), from Python. Inside jit an impossible set gives NaN."""
    from .compiled import compiled_call, under_trace

    check_last_axis("coe", coe, 6)
    if not under_trace(coe, mu):
        validate_coe(coe)
        check_mu(mu)
    return compiled_call(_coe_to_rv, f64(coe), f64(mu), core_ndims=(1, 0))


def _coe_to_rv(coe, mu):
    a, e, inc, raan, argp, nu = (coe[..., j] for j in range(6))
    p = a * (1.0 - e * e)
    p = jnp.where(p > 0.0, p, jnp.nan)
    r = p / (1.0 + e * jnp.cos(nu))
    r = jnp.where(r > 0.0, r, jnp.nan)
    P, Q = _rotation_perifocal_to_inertial(raan, inc, argp)
    sqrt_mu_p = jnp.sqrt(mu / p)
    cnu, snu = jnp.cos(nu)[..., None], jnp.sin(nu)[..., None]
    pos = r[..., None] * (cnu * P + snu * Q)
    vel = sqrt_mu_p[..., None] * (-snu * P + (e[..., None] + cnu) * Q)
    return jnp.concatenate([pos, vel], axis=-1)


def validate_coe(coe, name: str = "coe"):
    """Edge check of classical elements, for values from users and files.

    Args:
        coe: (..., 6) `[a, e, i, raan, argp, nu]` (km, rad).
        name: what the message calls them (a scenario key, say).

    Returns:
        coe as a float64 array (unchecked beyond shape and finiteness under a trace).

    Raises:
        ValueError: naming `name` and what is wrong: last axis not 6, non-finite values, e < 0, a <= 0 for an
            ellipse or a >= 0 for a hyperbola, e = 1, an inclination outside [0, pi], a true anomaly beyond
            a hyperbola's asymptotes."""
    check_last_axis(name, coe, 6)
    check_finite(name, coe)
    if not is_concrete(coe):
        return f64(coe)
    c = np.asarray(coe, dtype=np.float64)
    a, e, inc = c[..., 0], c[..., 1], c[..., 2]
    if np.any(e < 0):
        raise ValueError(f"{name}: eccentricity must be >= 0, got {e[e < 0]}")
    if np.any((e < 1) & (a <= 0)):
        raise ValueError(f"{name}: an ellipse (e < 1) needs a semi-major axis a > 0, got a = {a[(e < 1) & (a <= 0)]} km")
    if np.any((e > 1) & (a >= 0)):
        raise ValueError(f"{name}: a hyperbola (e > 1) needs a < 0 (a = -mu/(2*energy)), got a = {a[(e > 1) & (a >= 0)]} km")
    if np.any(e == 1):
        raise ValueError(f"{name}: e = 1 (parabola) has no finite semi-major axis; use equinoctial elements (p)")
    if np.any((inc < 0) | (inc > np.pi)):
        raise ValueError(f"{name}: inclination must be in [0, 180] deg, got {np.degrees(inc[(inc < 0) | (inc > np.pi)])} deg")
    beyond = (e > 1) & (1.0 + e * np.cos(c[..., 5]) <= 0)
    if np.any(beyond):
        raise ValueError(f"{name}: true anomaly beyond the hyperbola's asymptotes (|nu| >= arccos(-1/e))")
    return f64(c)


def rv_to_coe(state, mu):
    """Classical elements `[a, e, i, raan, argp, nu]` from a state; see the module doc for conventions.

    Args:
        state: states (..., 6) [r, v] (km, km/s); any leading shape.
        mu: gravitational parameter (km^3/s^2).

    Returns:
        Elements (..., 6): a (km, negative for a hyperbola), e, then i, raan, argp and nu in radians,
        with the module doc's choices for circular and equatorial orbits.

    Raises:
        ValueError: a last axis other than 6."""
    from .compiled import CHEAP_CHUNK, compiled_call

    check_last_axis("state", state, 6)
    return compiled_call(_rv_to_coe, f64(state), f64(mu), core_ndims=(1, 0), chunk=CHEAP_CHUNK)


def _rv_to_coe(state, mu):
    r, v = state[..., :3], state[..., 3:]
    rn = norm(r)
    h = jnp.cross(r, v)
    hn = norm(h)
    node = jnp.stack([-h[..., 1], h[..., 0], jnp.zeros_like(hn)], axis=-1)  # z x h
    nn = norm(node)
    v2 = jnp.sum(v * v, axis=-1)
    rdotv = jnp.sum(r * v, axis=-1)
    evec = ((v2 - mu / rn)[..., None] * r - rdotv[..., None] * v) / mu
    e = norm(evec)
    energy = 0.5 * v2 - mu / rn
    a = -mu / (2.0 * energy)
    inc = jnp.arctan2(nn, h[..., 2])

    circular = e < EPS
    equatorial = nn < EPS * hn
    hz_sign = jnp.where(h[..., 2] >= 0.0, 1.0, -1.0)

    raan = jnp.where(equatorial, 0.0, jnp.arctan2(h[..., 0], -h[..., 1]))
    h_cross_n = jnp.cross(h, node)
    h_cross_e = jnp.cross(h, evec)
    argp_general = jnp.arctan2(jnp.sum(h_cross_n * evec, -1) / hn, jnp.sum(node * evec, -1))
    argp_equatorial = jnp.arctan2(hz_sign * evec[..., 1], evec[..., 0])  # longitude of periapsis
    argp = jnp.where(circular, 0.0, jnp.where(equatorial, argp_equatorial, argp_general))

    nu_general = jnp.arctan2(jnp.sum(h_cross_e * r, -1) / hn, jnp.sum(evec * r, -1))
    u = jnp.arctan2(jnp.sum(h_cross_n * r, -1) / hn, jnp.sum(node * r, -1))  # argument of latitude
    true_longitude = jnp.arctan2(hz_sign * r[..., 1], r[..., 0])
    nu = jnp.where(circular, jnp.where(equatorial, true_longitude, u), nu_general)

    wrap = lambda x: jnp.mod(x, TWO_PI)
    return jnp.stack([a, e, inc, wrap(raan), wrap(argp), wrap(nu)], axis=-1)


def coe_to_equinoctial(coe):
    """Modified equinoctial elements from classical ones (the prograde set, Walker et al. 1985).

    Args:
        coe: classical elements (..., 6) `[a, e, i, raan, argp, nu]` (km, rad).

    Returns:
        (..., 6) `[p, f, g, h, k, L]`: semi-latus rectum p = a (1 - e^2) (km), f, g = e cos, sin(raan + argp),
        h, k = tan(i/2) cos, sin(raan), true longitude L = raan + argp + nu in [0, 2 pi) (rad); singular only
        at i = pi."""
    coe = f64(coe)
    a, e, inc, raan, argp, nu = (coe[..., j] for j in range(6))
    lon_peri = raan + argp
    t = jnp.tan(inc / 2.0)
    return jnp.stack(
        [a * (1 - e * e), e * jnp.cos(lon_peri), e * jnp.sin(lon_peri), t * jnp.cos(raan), t * jnp.sin(raan),
         jnp.mod(lon_peri + nu, TWO_PI)], axis=-1)


def _equinoctial_frame(h, k):
    """Unit vectors f_hat, g_hat of the equinoctial frame (Walker et al. 1985)."""
    s2 = 1.0 + h * h + k * k
    f_hat = jnp.stack([1.0 + h * h - k * k, 2 * h * k, -2 * k], axis=-1) / s2[..., None]
    g_hat = jnp.stack([2 * h * k, 1.0 - h * h + k * k, 2 * h], axis=-1) / s2[..., None]
    return f_hat, g_hat


def equinoctial_to_rv(eq, mu):
    """State from modified equinoctial elements, for any conic (parabolas included).

    Args:
        eq: (..., 6) `[p, f, g, h, k, L]` as in `coe_to_equinoctial` (p > 0, km; L in rad).
        mu: gravitational parameter (km^3/s^2).

    Returns:
        States (..., 6) `[r, v]` (km, km/s) in the frame of the elements."""
    eq = f64(eq)
    p, f, g, h, k, L = (eq[..., j] for j in range(6))
    f_hat, g_hat = _equinoctial_frame(h, k)
    cL, sL = jnp.cos(L), jnp.sin(L)
    r = p / (1.0 + f * cL + g * sL)
    sqrt_mu_p = jnp.sqrt(mu / p)
    pos = (r * cL)[..., None] * f_hat + (r * sL)[..., None] * g_hat
    vel = (sqrt_mu_p * -(g + sL))[..., None] * f_hat + (sqrt_mu_p * (f + cL))[..., None] * g_hat
    return jnp.concatenate([pos, vel], axis=-1)


def rv_to_equinoctial(state, mu):
    """Modified equinoctial elements from a state: defined for every orbit but i = pi (circular and
    equatorial ones included, where classical elements are singular).

    Args:
        state: (..., 6) `[r, v]` (km, km/s).
        mu: gravitational parameter (km^3/s^2).

    Returns:
        (..., 6) `[p, f, g, h, k, L]` as in `coe_to_equinoctial`."""
    state = f64(state)
    r, v = state[..., :3], state[..., 3:]
    rn = norm(r)
    hvec = jnp.cross(r, v)
    hn = norm(hvec)
    w = hvec / hn[..., None]
    p = hn * hn / mu
    h = -w[..., 1] / (1.0 + w[..., 2])
    k = w[..., 0] / (1.0 + w[..., 2])
    f_hat, g_hat = _equinoctial_frame(h, k)
    v2 = jnp.sum(v * v, -1)
    rdotv = jnp.sum(r * v, -1)
    evec = ((v2 - mu / rn)[..., None] * r - rdotv[..., None] * v) / mu
    L = jnp.arctan2(jnp.sum(r * g_hat, -1), jnp.sum(r * f_hat, -1))
    return jnp.stack([p, jnp.sum(evec * f_hat, -1), jnp.sum(evec * g_hat, -1), h, k, jnp.mod(L, TWO_PI)], -1)


def period(a, mu):
    """Orbital period 2 pi sqrt(a^3 / mu).

    Args:
        a: semi-major axes (km), any shape.
        mu: gravitational parameter (km^3/s^2).

    Returns:
        Periods (s); NaN where a <= 0 (open orbits)."""
    a = f64(a)
    return jnp.where(a > 0, TWO_PI * jnp.sqrt(jnp.where(a > 0, a, 1.0) ** 3 / mu), jnp.nan)
