"""Analytic two-body propagation with universal variables, for any conic and any sign of dt.

The universal Kepler equation is solved with the Laguerre-Conway iteration (Conway 1986, Celest. Mech.
39), which converges from crude starting points for ellipses, parabolas and hyperbolas alike. Elliptic
flights are first reduced modulo the period, so that many revolutions cost no more than one. The
universal anomaly is differentiated through the implicit function theorem, so `jax.grad` and `jax.jacfwd`
of `kepler` give the exact state transition matrix, not the derivative of an iteration.
"""
from __future__ import annotations

import jax.numpy as jnp
from jax import Array, lax
from jaxtyping import ArrayLike, Float

from .._array import check_last_axis, f64, implicit_root, norm
from ..compiled import compiled_call

_SERIES_LIMIT = 0.1  # |z| below which the Stumpff functions use their series (no cancellation)
_MAX_LAGUERRE = 60
_LAGUERRE_N = 5.0


def stumpff(z):
    """Stumpff functions C(z) = (1 - cos sqrt z)/z and S(z) = (sqrt z - sin sqrt z)/sqrt(z)^3, any real z."""
    z = f64(z)
    small = jnp.abs(z) < _SERIES_LIMIT
    zs = jnp.where(small, 1.0, z)  # keeps the closed forms (and their gradients) finite where unused
    s = jnp.sqrt(jnp.abs(zs))
    c_closed = jnp.where(zs > 0, (1.0 - jnp.cos(s)) / zs, (jnp.cosh(s) - 1.0) / -zs)
    s_closed = jnp.where(zs > 0, (s - jnp.sin(s)) / s**3, (jnp.sinh(s) - s) / s**3)
    # series: C = sum (-z)^k / (2k+2)!, S = sum (-z)^k / (2k+3)!; 8 terms reach 1e-17 at |z| = 0.1
    c_series, s_series, term_c, term_s = 0.0, 0.0, 0.5, 1.0 / 6.0
    for k in range(8):
        c_series = c_series + term_c
        s_series = s_series + term_s
        term_c = term_c * -z / ((2 * k + 3) * (2 * k + 4))
        term_s = term_s * -z / ((2 * k + 4) * (2 * k + 5))
    return jnp.where(small, c_series, c_closed), jnp.where(small, s_series, s_closed)


def _universal_residual(chi, dt, r0, sigma0, alpha, sqrt_mu):
    """F(chi) = sigma0 chi^2 C + (1 - alpha r0) chi^3 S + r0 chi - sqrt(mu) dt, sigma0 = r0.v0/sqrt(mu)."""
    z = alpha * chi * chi
    c, s = stumpff(z)
    return sigma0 * chi * chi * c + (1.0 - alpha * r0) * chi**3 * s + r0 * chi - sqrt_mu * dt


def _solve_universal(dt, r0, sigma0, alpha, sqrt_mu):
    # Starting point: the circular-orbit guess for ellipses, Vallado's (Algorithm 8) for hyperbolas,
    # guarded so that its logarithm stays defined; Laguerre-Conway is insensitive to the rest.
    chi_ell = sqrt_mu * dt * alpha
    a_hyp = 1.0 / jnp.where(alpha < 0, alpha, -1.0)
    arg = (-2.0 * sqrt_mu**2 * alpha * dt) / (
        sigma0 * sqrt_mu + jnp.sign(dt) * jnp.sqrt(-sqrt_mu**2 * a_hyp) * (1.0 - r0 * alpha))
    chi_hyp = jnp.sign(dt) * jnp.sqrt(-a_hyp) * jnp.log(jnp.where(arg > 0, arg, 1.0))
    chi_hyp = jnp.where(arg > 0, chi_hyp, sqrt_mu * dt / r0)
    chi0 = jnp.where(alpha > 0, chi_ell, jnp.where(alpha < 0, chi_hyp, sqrt_mu * dt / r0))

    n = _LAGUERRE_N

    def step(chi):
        z = alpha * chi * chi
        c, s = stumpff(z)
        F = sigma0 * chi * chi * c + (1.0 - alpha * r0) * chi**3 * s + r0 * chi - sqrt_mu * dt
        dF = sigma0 * chi * (1.0 - z * s) + (1.0 - alpha * r0) * chi * chi * c + r0  # = |r|
        d2F = sigma0 * (1.0 - z * c) + (1.0 - alpha * r0) * chi * (1.0 - z * s)
        root = jnp.sqrt(jnp.abs((n - 1.0) ** 2 * dF * dF - n * (n - 1.0) * F * d2F))
        return n * F / (dF + jnp.where(dF >= 0, root, -root))

    def cond(carry):
        i, chi, delta = carry
        return (i < _MAX_LAGUERRE) & jnp.any(jnp.abs(delta) > 1e-14 * (1.0 + jnp.abs(chi)))

    def body(carry):
        i, chi, _ = carry
        delta = step(chi)
        delta = jnp.where(jnp.isfinite(delta), delta, 0.0)
        return i + 1, chi - delta, delta

    _, chi, _ = lax.while_loop(cond, body, (0, chi0, jnp.full_like(chi0, jnp.inf)))
    return chi


_universal_anomaly = implicit_root(_universal_residual, _solve_universal)


def kepler(state: Float[ArrayLike, "*batch 6"], dt: Float[ArrayLike, "*batch"], mu: float) -> Float[Array, "*batch 6"]:
    """Two-body state after `dt` seconds from `state`, for any conic and either sign of dt.

    Jit, vmap and grad compose; derivatives are those of the exact solution. Called from Python, it runs
    as one compiled program per padded batch size (`homa_jax.compiled`).

    Args:
        state: [r, v] (km, km/s); its leading shape broadcasts with dt's.
        dt: time of flight (s), negative to go backwards.
        mu: gravitational parameter (km^3/s^2).

    Returns:
        The states [r, v] after dt; NaN where the position is zero.

    Raises:
        ValueError: a last axis of state other than 6.
    """
    check_last_axis("state", state, 6)
    return compiled_call(_kepler, state, dt, mu, core_ndims=(1, 0, 0))


def _conic(state, mu):
    """(r0 vector, v0 vector, |r0| (NaN where zero), sqrt(mu), sigma0 = r0.v0 / sqrt(mu), alpha = 1/a) of the
    conic through `state` (..., 6)."""
    r0v, v0v = state[..., :3], state[..., 3:]
    r0 = norm(r0v)
    r0 = jnp.where(r0 > 0, r0, jnp.nan)
    sqrt_mu = jnp.sqrt(jnp.asarray(mu, jnp.float64))
    sigma0 = jnp.sum(r0v * v0v, -1) / sqrt_mu
    alpha = 2.0 / r0 - jnp.sum(v0v * v0v, -1) / mu
    return r0v, v0v, r0, sqrt_mu, sigma0, alpha


def _lagrange(r0v, v0v, r0, sqrt_mu, alpha, chi, dt):
    """The state (..., 6) at universal anomaly chi, dt seconds on, from Lagrange's f and g."""
    z = alpha * chi * chi
    c, s = stumpff(z)
    f = 1.0 - chi * chi / r0 * c
    g = dt - chi**3 * s / sqrt_mu
    r = f[..., None] * r0v + g[..., None] * v0v
    rn = norm(r)
    fdot = sqrt_mu / (rn * r0) * chi * (z * s - 1.0)
    gdot = 1.0 - chi * chi / rn * c
    v = fdot[..., None] * r0v + gdot[..., None] * v0v
    return jnp.concatenate([r, v], axis=-1)


def _kepler(state, dt, mu):
    state, dt = f64(state), f64(dt)
    state, dt = jnp.broadcast_arrays(state, dt[..., None])
    dt = dt[..., 0]
    r0v, v0v, r0, sqrt_mu, sigma0, alpha = _conic(state, mu)

    # Ellipses: remove whole periods (exact for two-body motion), so the iteration sees |dt| <= T/2.
    alpha_pos = jnp.where(alpha > 0, alpha, 1.0)
    T = 2.0 * jnp.pi / (sqrt_mu * alpha_pos**1.5)
    dt_red = jnp.where(alpha > 0, dt - T * lax.stop_gradient(jnp.round(dt / T)), dt)

    chi = _universal_anomaly(dt_red, r0, sigma0, alpha, sqrt_mu * jnp.ones_like(dt))
    return _lagrange(r0v, v0v, r0, sqrt_mu, alpha, chi, dt_red)


def arc_universal_anomaly(state, dt, mu):
    """The universal anomaly chi (km^0.5) swept by the conic through `state` (..., 6) over dt (...) seconds,
    whole revolutions included: sqrt(mu) dt = integral of |r| dchi, so chi is the independent variable in
    which dt = |r| dchi / sqrt(mu) (Sundman's transformation) spaces equal steps by the radius."""
    state, dt = f64(state), f64(dt)
    _, _, r0, sqrt_mu, sigma0, alpha = _conic(state, mu)
    alpha_pos = jnp.where(alpha > 0, alpha, 1.0)
    period = 2.0 * jnp.pi / (sqrt_mu * alpha_pos**1.5)
    revs = jnp.where(alpha > 0, jnp.round(dt / period), 0.0)
    chi = _universal_anomaly(dt - revs * period, r0, sigma0, alpha, sqrt_mu * jnp.ones_like(dt))
    return chi + revs * 2.0 * jnp.pi / jnp.sqrt(alpha_pos)


def at_universal_anomaly(state, chi, mu):
    """(the state (..., 6), the time (...) s) on the conic through `state` at universal anomaly chi (...),
    whole revolutions included: the inverse of `arc_universal_anomaly`, in closed form."""
    state, chi = f64(state), f64(chi)
    r0v, v0v, r0, sqrt_mu, sigma0, alpha = _conic(state, mu)
    dt = _universal_residual(chi, 0.0, r0, sigma0, alpha, sqrt_mu) / sqrt_mu  # Kepler's equation
    return _lagrange(r0v, v0v, r0, sqrt_mu, alpha, chi, dt), dt


def perigee_ahead(state, dt, mu):
    """Perigee radius of the conic through `state`, and whether it is reached within the next dt seconds."""
    r, v = state[..., :3], state[..., 3:]
    rn = norm(r)
    rv = jnp.sum(r * v, -1)
    energy = 0.5 * jnp.sum(v * v, -1) - mu / rn
    h = norm(jnp.cross(r, v))
    ecc = jnp.sqrt(jnp.maximum(0.0, 1.0 + 2.0 * energy * h * h / mu**2))
    rp = h * h / (mu * (1.0 + ecc))
    # time to the next perigee: from the eccentric/hyperbolic anomaly of the state
    a = -mu / (2.0 * jnp.where(energy != 0, energy, -1e-30))
    ell = energy < 0
    a_e = jnp.where(ell, a, 1.0)
    n_e = jnp.sqrt(mu / a_e**3)
    cosE = (1.0 - rn / a_e) / jnp.where(ecc > 0, ecc, 1.0)
    sinE = rv / jnp.sqrt(mu * a_e) / jnp.where(ecc > 0, ecc, 1.0)
    M = jnp.arctan2(sinE, cosE) - ecc * sinE
    t_to_peri_ell = jnp.mod(-M, 2 * jnp.pi) / n_e
    # open orbits: the perigee lies ahead only while approaching (r . v < 0)
    a_h = jnp.where(ell, -1.0, a)
    n_h = jnp.sqrt(mu / (-a_h) ** 3)
    sinhH = rv / jnp.sqrt(mu * -a_h) / jnp.where(ecc > 0, ecc, 1.0)
    Mh = ecc * sinhH - jnp.arcsinh(sinhH)
    t_to_peri_hyp = jnp.where(rv < 0, -Mh / n_h, jnp.inf)
    t_to_peri = jnp.where(ell, t_to_peri_ell, t_to_peri_hyp)
    return rp, (t_to_peri <= dt) | (ell & (dt >= 2 * jnp.pi / n_e))


def arc_min_radius(state, dt, mu, end_state):
    """Smallest radius (km) along the conic from `state` over the next dt seconds, which ends at end_state:
    the perigee where the arc passes it, else the nearer of its two ends."""
    rp, passes = perigee_ahead(state, dt, mu)
    ends = jnp.minimum(norm(state[..., :3]), norm(end_state[..., :3]))
    return jnp.where(passes, jnp.minimum(rp, ends), ends)
