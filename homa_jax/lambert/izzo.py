"""Lambert's problem by Izzo's method (Izzo 2015, "Revisiting Lambert's problem", CMDA 121; arXiv 1403.2705).

Written on arrays of any leading shape, with bounded `lax` loops and `jnp.where` branches, so that one
jitted call solves a whole population. Variables follow the paper: lambda (geometry), x (the unknown),
y = sqrt(1 - lambda^2 (1 - x^2)), non-dimensional time T = sqrt(2 mu / s^3) tof.

Time of flight T(x): Lancaster's closed form away from the parabola, Battin's hypergeometric series where
its argument S1 is small (near x = 1, and for lambda near 1 where the closed form cancels). Roots by
Householder's third-order iteration from the paper's initial guesses, with the middle-region guess in
its corrected form x0 = exp(ln 2 ln(T/T0) / ln(T1/T0)) - 1 (poliastro issue 1362). For revs >= 1 a
solution exists only when T >= T_min(revs); T_min is found by Halley's iteration on dT/dx = 0.

Derivatives: x(lambda, T) is differentiated with the implicit function theorem on T(x, lambda) - T* = 0
(`implicit_root`), so forward and reverse mode are exact wherever the solver converged.
"""
from __future__ import annotations

from functools import lru_cache

import jax.numpy as jnp
from jax import lax

from .._array import implicit_root, norm

_SERIES_S1 = 0.25  # Battin's series where |S1| < this: 32 terms reach 1e-19 there
_SERIES_TERMS = 32
_MAX_HOUSEHOLDER = 20
_X_TOL = 1e-13
_HALLEY_TMIN = 12
_CONVERGED_RTOL = 1e-11  # |T(x) - T*| / T* below which a lane counts as solved


def _y(x, lam):
    return jnp.sqrt(jnp.maximum(1.0 - lam * lam * (1.0 - x * x), 0.0))


def _tof_series(x, lam, y):
    """Battin's form T = (eta^3 Q + 4 lambda eta) / 2, Q = 4/3 2F1(3, 1; 5/2; S1), revs = 0."""
    eta = y - lam * x
    s1 = 0.5 * (1.0 - lam - x * eta)
    s1 = jnp.clip(s1, -_SERIES_S1, _SERIES_S1)  # the other branch is used outside; keeps this one finite
    term, total = jnp.ones_like(x), jnp.zeros_like(x)
    for k in range(_SERIES_TERMS):
        total = total + term
        term = term * ((3.0 + k) / (2.5 + k)) * s1
    return 0.5 * (eta**3 * (4.0 / 3.0) * total + 4.0 * lam * eta)


def _tof_lancaster(x, lam, y, revs):
    """Lancaster's closed form T = [(psi + M pi)/sqrt|1 - x^2| - x + lambda y] / (1 - x^2)."""
    one_minus_x2 = 1.0 - x * x
    safe = jnp.where(jnp.abs(one_minus_x2) > 1e-12, one_minus_x2, 1e-12)
    ell = safe > 0
    cos_psi = x * y + lam * safe
    psi_ell = jnp.arccos(jnp.clip(jnp.where(ell, cos_psi, 0.0), -1.0, 1.0))
    psi_hyp = jnp.arccosh(jnp.maximum(jnp.where(ell, 1.0, cos_psi), 1.0))
    psi = jnp.where(ell, psi_ell, psi_hyp)
    return ((psi + revs * jnp.pi) / jnp.sqrt(jnp.abs(safe)) - x + lam * y) / safe


def time_of_flight(x, lam, revs: int = 0):
    """Non-dimensional time of flight T(x; lambda, revs), element-wise."""
    y = _y(x, lam)
    if revs > 0:
        return _tof_lancaster(x, lam, y, revs)
    eta = y - lam * x
    s1 = 0.5 * (1.0 - lam - x * eta)
    use_series = jnp.abs(s1) < _SERIES_S1
    return jnp.where(use_series, _tof_series(x, lam, y), _tof_lancaster(x, lam, y, 0))


def _tof_derivatives(x, T, lam):
    """dT/dx, d2T/dx2, d3T/dx3 from T itself (Izzo 2015, eq. 22); singular only exactly at x = 1."""
    one_minus_x2 = 1.0 - x * x
    d = jnp.where(jnp.abs(one_minus_x2) > 1e-14, one_minus_x2, 1e-14)
    y = _y(x, lam)
    y = jnp.where(y > 0, y, 1e-300)
    l2, l3 = lam * lam, lam**3
    dT = (3.0 * T * x - 2.0 + 2.0 * l3 * x / y) / d
    d2T = (3.0 * T + 5.0 * x * dT + 2.0 * (1.0 - l2) * l3 / y**3) / d
    d3T = (7.0 * x * d2T + 8.0 * dT - 6.0 * (1.0 - l2) * l2 * l3 * x / y**5) / d
    return dT, d2T, d3T


def _householder(x0, lam, T_target, revs):
    def cond(carry):
        i, x, dx = carry
        return (i < _MAX_HOUSEHOLDER) & jnp.any(jnp.abs(dx) > _X_TOL)

    def body(carry):
        i, x, _ = carry
        T = time_of_flight(x, lam, revs)
        f = T - T_target
        d1, d2, d3 = _tof_derivatives(x, T, lam)
        num = f * (d1 * d1 - 0.5 * f * d2)
        den = d1 * (d1 * d1 - f * d2) + d3 * f * f / 6.0
        dx = jnp.where(den != 0, num / jnp.where(den != 0, den, 1.0), 0.0)
        dx = jnp.where(jnp.isfinite(dx), dx, 0.0)
        x_new = x - dx
        # stay inside the domain: x > -1 always, x < 1 for multi-revolution (elliptic) solutions
        upper = 1.0 - 1e-15 if revs > 0 else jnp.inf
        x_new = jnp.clip(x_new, -1.0 + 1e-15, upper)
        return i + 1, x_new, x_new - x

    _, x, _ = lax.while_loop(cond, body, (0, x0, jnp.full_like(x0, jnp.inf)))
    return x


def _initial_guess(lam, T, revs, right_branch):
    if revs == 0:
        T0 = jnp.arccos(lam) + lam * jnp.sqrt(1.0 - lam * lam)
        T1 = 2.0 / 3.0 * (1.0 - lam**3)
        x_long = (T0 / T) ** (2.0 / 3.0) - 1.0
        x_short = 2.5 * T1 / T * (T1 - T) / jnp.where(1.0 - lam**5 != 0, 1.0 - lam**5, 1e-300) + 1.0
        ratio = jnp.log(jnp.where(T1 != T0, T1 / T0, 2.0))
        x_mid = jnp.exp(jnp.log(2.0) * jnp.log(T / T0) / jnp.where(ratio != 0, ratio, 1.0)) - 1.0
        return jnp.where(T >= T0, x_long, jnp.where(T < T1, x_short, x_mid))
    if right_branch:
        q = (8.0 * T / (revs * jnp.pi)) ** (2.0 / 3.0)
    else:
        q = ((revs * jnp.pi + jnp.pi) / (8.0 * T)) ** (2.0 / 3.0)
    return (q - 1.0) / (q + 1.0)


def minimum_time_of_flight(lam, revs: int):
    """(x, T) of the minimum non-dimensional time of flight for `revs` >= 1 (Halley on dT/dx = 0)."""
    def body(_, x):
        T = time_of_flight(x, lam, revs)
        d1, d2, d3 = _tof_derivatives(x, T, lam)
        den = 2.0 * d2 * d2 - d1 * d3
        step = jnp.where(den != 0, 2.0 * d1 * d2 / jnp.where(den != 0, den, 1.0), 0.0)
        return jnp.clip(x - jnp.where(jnp.isfinite(step), step, 0.0), -1.0 + 1e-12, 1.0 - 1e-12)

    x = lax.fori_loop(0, _HALLEY_TMIN, body, jnp.zeros_like(lam))
    return x, time_of_flight(x, lam, revs)


@lru_cache(maxsize=None)
def _x_solver(revs: int, right_branch: bool):
    """x(lambda, T) for one (revs, branch), differentiable through the implicit function theorem."""

    def residual(x, lam, T):
        return time_of_flight(x, lam, revs) - T

    def solve(lam, T):
        return _householder(_initial_guess(lam, T, revs, right_branch), lam, T, revs)

    return implicit_root(residual, solve)


def lambert_izzo(r1, r2, tof, mu, revs: int = 0, prograde: bool = True, right_branch: bool = False):
    """Core solver: returns (v1, v2, ok) for arrays r1, r2 (..., 3), tof (...), broadcast together.

    ok is False (and v1, v2 are NaN) where no solution exists or the geometry is degenerate: tof <= 0,
    r1 or r2 zero, a transfer angle of exactly 0 or 180 degrees (transfer plane undefined), revs
    too high for the time of flight, or no convergence."""
    r1, r2 = jnp.broadcast_arrays(r1, r2)
    tof = jnp.broadcast_to(tof, r1.shape[:-1])
    r1n, r2n = norm(r1), norm(r2)
    chord = r2 - r1
    c = norm(chord)
    s = 0.5 * (r1n + r2n + c)
    good_r = (r1n > 0) & (r2n > 0)
    r1n_s, r2n_s = jnp.where(good_r, r1n, 1.0), jnp.where(good_r, r2n, 1.0)
    ir1, ir2 = r1 / r1n_s[..., None], r2 / r2n_s[..., None]
    h = jnp.cross(ir1, ir2)
    hn = norm(h)
    planar = hn > 1e-12  # sin(transfer angle): below this the transfer plane is undefined
    ih = h / jnp.where(planar, hn, 1.0)[..., None]
    s_safe = jnp.where(good_r & (s > 0), s, 1.0)
    # lambda = sqrt(r1 r2) cos(theta/2) / s, with cos(theta/2) = |ir1 + ir2| / 2: unlike 1 - c/s this keeps
    # full relative precision near 180 degrees, where v1 is most sensitive to lambda
    lam = jnp.clip(jnp.sqrt(r1n_s * r2n_s) * norm(ir1 + ir2) / (2.0 * s_safe), 0.0, 1.0)
    it1, it2 = jnp.cross(ih, ir1), jnp.cross(ih, ir2)
    # transfer angle > 180 deg for the asked direction of motion: negative lambda, reversed tangents
    flip = (ih[..., 2] < 0) if prograde else (ih[..., 2] >= 0)
    sign = jnp.where(flip, -1.0, 1.0)
    lam = sign * lam
    it1, it2 = sign[..., None] * it1, sign[..., None] * it2

    valid_tof = tof > 0
    T = jnp.sqrt(2.0 * mu / s_safe**3) * jnp.where(valid_tof, tof, 1.0)
    ok = good_r & planar & valid_tof
    if revs > 0:
        _, t_min = minimum_time_of_flight(lam, revs)
        ok = ok & (T >= t_min)
    lam_s, T_s = jnp.where(ok, lam, 0.5), jnp.where(ok, T, 10.0 + 10.0 * revs)  # a well-posed dummy lane
    x = _x_solver(revs, right_branch)(lam_s, T_s)
    ok = ok & (jnp.abs(time_of_flight(x, lam_s, revs) - T_s) <= _CONVERGED_RTOL * T_s)

    y = _y(x, lam_s)
    gamma = jnp.sqrt(mu * s_safe / 2.0)
    rho = (r1n_s - r2n_s) / jnp.where(c > 0, c, 1.0)
    sigma = jnp.sqrt(jnp.clip(1.0 - rho * rho, 0.0, 1.0))
    vr1 = gamma * ((lam_s * y - x) - rho * (lam_s * y + x)) / r1n_s
    vr2 = -gamma * ((lam_s * y - x) + rho * (lam_s * y + x)) / r2n_s
    vt = gamma * sigma * (y + lam_s * x)
    v1 = vr1[..., None] * ir1 + (vt / r1n_s)[..., None] * it1
    v2 = vr2[..., None] * ir2 + (vt / r2n_s)[..., None] * it2
    nan = jnp.nan
    return jnp.where(ok[..., None], v1, nan), jnp.where(ok[..., None], v2, nan), ok
