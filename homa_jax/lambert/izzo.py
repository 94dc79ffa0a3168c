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

from .._array import implicit_root

# Battin's series where |S1| < 0.1 (18 terms reach 2e-15 there); Lancaster's form is within 1.4e-14
# of the series for 0.1 < |S1| < 0.25 (checked on a 3000 x 3000 grid of x and lambda)
_SERIES_S1 = 0.1
_SERIES_TERMS = 18
_MAX_HOUSEHOLDER = 20
# Stop once every step is below this: Izzo's tolerances (1e-5 for revs = 0, 1e-8 for revs >= 1); the
# iteration is cubic, so the error left after such a step is below 1e-14 (checked against pykep).
_X_STOP = (1e-5, 1e-8)
_HALLEY_TMIN = 12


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
    """Lancaster's closed form T = [(psi + M pi)/sqrt|1 - x^2| - x + lambda y] / (1 - x^2).

    cos(psi) = x y + lambda (1 - x^2) on ellipses, cosh(psi) = the same on hyperbolas; psi is taken
    as 2 atan(w / (1 + z)) or log1p(z - 1 + w) with w = sqrt|1 - z^2|, which cost about half of
    arccos and arccosh on the CPU and keep full precision near z = 1."""
    one_minus_x2 = 1.0 - x * x
    safe = jnp.where(jnp.abs(one_minus_x2) > 1e-12, one_minus_x2, 1e-12)
    ell = safe > 0
    z = x * y + lam * safe
    w = jnp.sqrt(jnp.abs((1.0 - z) * (1.0 + z)))
    one_plus_z = jnp.where(ell & (1.0 + z > 0), 1.0 + z, 1e-300)
    psi = jnp.where(ell, 2.0 * jnp.arctan(w / one_plus_z), jnp.log1p(jnp.where(ell, 0.0, z - 1.0 + w)))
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
    """Householder iterations until every lane's step is below its stop tolerance; returns (x, converged).

    A lane counts as converged when its last step was such a small root step; a step cut short by the
    domain edge never counts, which catches lanes pinned there with no root."""
    stop = _X_STOP[0] if revs == 0 else _X_STOP[1]

    upper = 1.0 - 1e-15 if revs > 0 else jnp.inf  # multi-revolution solutions are ellipses: x < 1

    def cond(carry):
        i, _, dx = carry
        return (i < _MAX_HOUSEHOLDER) & jnp.any(jnp.abs(dx) > stop)

    def body(carry):
        i, x, _ = carry
        T = time_of_flight(x, lam, revs)
        f = T - T_target
        d1, d2, d3 = _tof_derivatives(x, T, lam)
        num = f * (d1 * d1 - 0.5 * f * d2)
        den = d1 * (d1 * d1 - f * d2) + d3 * f * f / 6.0
        dx = jnp.where(den != 0, num / jnp.where(den != 0, den, 1.0), jnp.inf)
        dx = jnp.where(jnp.isfinite(dx), dx, jnp.inf)
        x_new = jnp.clip(x - jnp.where(jnp.isfinite(dx), dx, 0.0), -1.0 + 1e-15, upper)
        # a step cut by the domain edge is not a root step: report it as large
        dx = jnp.where(x_new == x - dx, dx, jnp.inf)
        return i + 1, x_new, dx

    _, x, dx = lax.while_loop(cond, body, (0, x0, jnp.full_like(x0, jnp.inf)))
    return x, jnp.abs(dx) <= stop


def _initial_guess(lam, T, revs, right_branch):
    if revs == 0:
        T0 = jnp.arccos(lam) + lam * jnp.sqrt(1.0 - lam * lam)
        T1 = 2.0 / 3.0 * (1.0 - lam**3)
        # long: (T0/T)^(2/3) - 1; middle (corrected form): exp(ln 2 ln(T/T0) / ln(T1/T0)) - 1; one log, one exp
        log_ratio = jnp.log(T / T0)
        log_t1 = jnp.log(jnp.where(T1 != T0, T1 / T0, 2.0))
        exponent = jnp.where(T >= T0, -2.0 / 3.0 * log_ratio, jnp.log(2.0) * log_ratio / log_t1)
        x_smooth = jnp.exp(exponent) - 1.0
        x_short = 2.5 * T1 / T * (T1 - T) / jnp.where(1.0 - lam**5 != 0, 1.0 - lam**5, 1e-300) + 1.0
        return jnp.where(T < T1, x_short, x_smooth)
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
    """(x, converged)(lambda, T) for one (revs, branch); x differentiable by the implicit function theorem."""

    def residual(x, lam, T):
        return time_of_flight(x, lam, revs) - T

    def solve(lam, T):
        return _householder(_initial_guess(lam, T, revs, right_branch), lam, T, revs)

    return implicit_root(residual, solve, has_aux=True)


def _norm3(x, y, z):
    sq = x * x + y * y + z * z
    return jnp.where(sq > 0, jnp.sqrt(jnp.where(sq > 0, sq, 1.0)), 0.0)


def _cross3(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def lambert_izzo(r1, r2, tof, mu, revs: int = 0, prograde: bool = True, right_branch: bool = False):
    """Core solver: returns (v1, v2, ok) for arrays r1, r2 (..., 3), tof (...), broadcast together.

    ok is False (and v1, v2 are NaN) where no solution exists or the geometry is degenerate: tof <= 0,
    r1 or r2 zero, a transfer angle of exactly 0 or 180 degrees (transfer plane undefined), revs
    too high for the time of flight, or no convergence.

    Vectors are handled as separate component arrays: on the CPU that is faster than reductions over
    a trailing axis of 3. The tangential directions are formed as ih x ir (not as combinations of r1
    and r2), which keeps them exactly perpendicular to ir near 180 degrees, where ih itself is poorly
    determined: an error in ih then only tilts the plane instead of leaking into the radial velocity."""
    r1, r2 = jnp.broadcast_arrays(r1, r2)
    tof = jnp.broadcast_to(tof, r1.shape[:-1])
    p1 = tuple(r1[..., k] for k in range(3))
    p2 = tuple(r2[..., k] for k in range(3))
    r1n, r2n = _norm3(*p1), _norm3(*p2)
    c = _norm3(*(b - a for a, b in zip(p1, p2)))
    s = 0.5 * (r1n + r2n + c)
    good_r = (r1n > 0) & (r2n > 0)
    r1n_s, r2n_s = jnp.where(good_r, r1n, 1.0), jnp.where(good_r, r2n, 1.0)
    ir1 = tuple(a / r1n_s for a in p1)
    ir2 = tuple(b / r2n_s for b in p2)
    h = _cross3(ir1, ir2)
    sin_theta = _norm3(*h)  # of the shorter way round, in [0, 1]
    planar = sin_theta > 1e-12  # below this the transfer plane is undefined (0 or 180 degrees)
    s_safe = jnp.where(good_r & (s > 0), s, 1.0)
    # lambda = sqrt(r1 r2) cos(theta/2) / s, with cos(theta/2) = |ir1 + ir2| / 2: unlike 1 - c/s this keeps
    # full relative precision near 180 degrees, where v1 is most sensitive to lambda
    lam = jnp.clip(jnp.sqrt(r1n_s * r2n_s) * _norm3(*(a + b for a, b in zip(ir1, ir2))) / (2.0 * s_safe), 0.0, 1.0)
    # transfer angle > 180 deg for the asked direction of motion: negative lambda, reversed tangents
    flip = (h[2] < 0) if prograde else (h[2] >= 0)
    sign = jnp.where(flip, -1.0, 1.0)
    lam = sign * lam

    valid_tof = tof > 0
    T = jnp.sqrt(2.0 * mu / s_safe**3) * jnp.where(valid_tof, tof, 1.0)
    ok = good_r & planar & valid_tof
    if revs > 0:
        _, t_min = minimum_time_of_flight(lam, revs)
        ok = ok & (T >= t_min)
    lam_s, T_s = jnp.where(ok, lam, 0.5), jnp.where(ok, T, 10.0 + 10.0 * revs)  # a well-posed dummy lane
    x, converged = _x_solver(revs, right_branch)(lam_s, T_s)
    ok = ok & converged & jnp.isfinite(x)
    x = jnp.where(ok, x, 0.0)

    y = _y(x, lam_s)
    gamma = jnp.sqrt(mu * s_safe / 2.0)
    rho = (r1n_s - r2n_s) / jnp.where(c > 0, c, 1.0)
    sigma = jnp.sqrt(jnp.clip(1.0 - rho * rho, 0.0, 1.0))
    vr1 = gamma * ((lam_s * y - x) - rho * (lam_s * y + x)) / r1n_s
    vr2 = -gamma * ((lam_s * y - x) + rho * (lam_s * y + x)) / r2n_s
    vt = gamma * sigma * (y + lam_s * x)
    ih = tuple(k / jnp.where(planar, sin_theta, 1.0) for k in h)
    it1, it2 = _cross3(ih, ir1), _cross3(ih, ir2)
    vt1, vt2 = sign * vt / r1n_s, sign * vt / r2n_s
    v1 = jnp.stack([jnp.where(ok, vr1 * a + vt1 * t, jnp.nan) for a, t in zip(ir1, it1)], axis=-1)
    v2 = jnp.stack([jnp.where(ok, vr2 * b + vt2 * t, jnp.nan) for b, t in zip(ir2, it2)], axis=-1)
    return v1, v2, ok
