"""Izzo's non-dimensional time of flight T(x; lambda, revs), its derivatives in x, and the minimum time
of flight of multi-revolution transfers (Halley's iteration on dT/dx = 0)."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .fastmath import acos_acosh, horner

# Battin's series where |S1| < 0.1; Lancaster's form is within 1.4e-14 of the series for 0.1 < |S1| < 0.25
# (checked on a 3000 x 3000 grid of x and lambda)
SERIES_S1 = 0.1
# 2F1(3, 1; 5/2; S1) on |S1| <= 0.1 as a polynomial of degree 12 (instead of 18 terms of the series):
# least-squares fit at 200 Chebyshev nodes in 40-digit arithmetic (mpmath), within 8e-17 relative there
Q_POLY = (1.0, 1.1999999999999915, 1.3714285714285381, 1.523809523833436, 1.662337662390937,
           1.790209771107418, 1.909557077640812, 2.021890533676451, 2.1283080438813364, 2.228561187154101,
           2.325258299229419, 2.5058576748173977, 2.6052198653108287)


def is_multi(revs) -> bool:
    """Whether `revs` selects the multi-revolution solver: a whole number >= 1, or an array of them (one
    per lane, traced or not: one compiled program for every number of revolutions). 0 is the only static
    value of the zero-revolution solver, whose time of flight and iterations differ in form."""
    return not (isinstance(revs, (int, np.integer)) and revs == 0)


def y_of_x(x, lam):
    return jnp.sqrt(jnp.maximum(1.0 - lam * lam * (1.0 - x * x), 0.0))


def _tof_series(x, lam, y):
    """Battin's form T = (eta^3 Q + 4 lambda eta) / 2, Q = 4/3 2F1(3, 1; 5/2; S1), revs = 0."""
    eta = y - lam * x
    s1 = 0.5 * (1.0 - lam - x * eta)
    s1 = jnp.clip(s1, -SERIES_S1, SERIES_S1)  # the other branch is used outside; keeps this one finite
    total = horner(Q_POLY, s1)
    return 0.5 * (eta**3 * (4.0 / 3.0) * total + 4.0 * lam * eta)


def _tof_lancaster(x, lam, y, revs):
    """Lancaster's closed form T = [(psi + M pi)/sqrt|1 - x^2| - x + lambda y] / (1 - x^2).

    cos(psi) = x y + lambda (1 - x^2) and sin(psi) = sqrt(1 - x^2) (y - lambda x) on ellipses, cosh and
    sinh on hyperbolas (`acos_acosh`). sin(psi) from this product, not from sqrt(1 - cos^2): near psi = 0
    or pi (lambda near +-1) cos(psi) is within rounding of +-1 and 1 - cos^2 keeps no correct digit."""
    one_minus_x2 = 1.0 - x * x
    safe = jnp.where(jnp.abs(one_minus_x2) > 1e-12, one_minus_x2, 1e-12)
    z = x * y + lam * safe
    root = jnp.sqrt(jnp.abs(safe))
    psi = acos_acosh(z, root * jnp.maximum(y - lam * x, 0.0), safe > 0)  # y >= |lambda x|, but for rounding
    inv = 1.0 / safe
    return ((psi + revs * jnp.pi) / root - x + lam * y) * inv


def time_of_flight(x, lam, revs=0):
    """Non-dimensional time of flight T(x; lambda, revs), element-wise (revs: 0, or see `is_multi`)."""
    y = y_of_x(x, lam)
    if is_multi(revs):
        return _tof_lancaster(x, lam, y, revs)
    eta = y - lam * x
    s1 = 0.5 * (1.0 - lam - x * eta)
    use_series = jnp.abs(s1) < SERIES_S1
    return jnp.where(use_series, _tof_series(x, lam, y), _tof_lancaster(x, lam, y, 0))


def tof_derivatives(x, T, lam):
    """dT/dx, d2T/dx2, d3T/dx3 from T itself (Izzo 2015, eq. 22); singular only exactly at x = 1."""
    one_minus_x2 = 1.0 - x * x
    inv_d = 1.0 / jnp.where(jnp.abs(one_minus_x2) > 1e-14, one_minus_x2, 1e-14)
    y = y_of_x(x, lam)
    inv_y = 1.0 / jnp.where(y > 0, y, 1e-300)  # one division for y, y^3 and y^5
    inv_y2 = inv_y * inv_y
    l2, l3 = lam * lam, lam**3
    dT = (3.0 * T * x - 2.0 + 2.0 * l3 * x * inv_y) * inv_d
    d2T = (3.0 * T + 5.0 * x * dT + 2.0 * (1.0 - l2) * l3 * inv_y * inv_y2) * inv_d
    d3T = (7.0 * x * d2T + 8.0 * dT - 6.0 * (1.0 - l2) * l2 * l3 * x * inv_y * inv_y2 * inv_y2) * inv_d
    return dT, d2T, d3T


def dtof_dx(x, T, lam, revs):
    """dT/dx at fixed lambda: Izzo's eq. 22 from T itself, or, where Battin's series is used (around the
    parabola x = 1, where eq. 22 divides 0 by 0), the derivative of the series, a polynomial."""
    d1 = tof_derivatives(x, T, lam)[0]
    if is_multi(revs):
        return d1
    y = y_of_x(x, lam)
    eta = y - lam * x
    use_series = jnp.abs(0.5 * (1.0 - lam - x * eta)) < SERIES_S1
    _, d_series = jax.jvp(lambda x_: _tof_series(x_, lam, y_of_x(x_, lam)), (x,), (jnp.ones_like(x),))
    return jnp.where(use_series, d_series, d1)
# T_min: after a Halley step below _HALLEY_STOP the cubic iteration leaves x within 1e-20 of the minimum;
# at most _HALLEY_TMIN steps (plain, bracketed: room for the bisection steps)
_HALLEY_TMIN, _HALLEY_STOP = (12, 40), 1e-9


def _halley_tmin(lam, revs, lanes, bracketed):
    """(x, last step) of the minimum of T for `revs` >= 1, on `lanes` (others stay at x = 0): Halley's
    iteration on dT/dx = 0 from x = 0 until every step is below _HALLEY_STOP (at most _HALLEY_TMIN steps).

    bracketed: T -> inf at both ends x -> -1, 1, so dT/dx changes sign once, at the minimum; each step then
    narrows a bracket [lo, hi] of it, and a Halley step that would leave the bracket is replaced by bisection."""
    def cond(carry):
        i, *_, step = carry
        return (i < _HALLEY_TMIN[bracketed]) & jnp.any(lanes & ~(jnp.abs(step) <= _HALLEY_STOP))

    def body(carry):
        i, x, lo, hi, _ = carry
        T = time_of_flight(x, lam, revs)
        d1, d2, d3 = tof_derivatives(x, T, lam)
        den = 2.0 * d2 * d2 - d1 * d3
        x_halley = x - 2.0 * d1 * d2 / jnp.where(den != 0, den, 1.0)
        if bracketed:
            lo, hi = jnp.where(d1 < 0, x, lo), jnp.where(d1 < 0, hi, x)
            inside = (den != 0) & (x_halley >= lo) & (x_halley <= hi)  # False where not finite
            x_new = jnp.where(inside, x_halley, 0.5 * (lo + hi))
        else:
            x_new = jnp.clip(jnp.where((den != 0) & jnp.isfinite(x_halley), x_halley, x), lo, hi)
        x_new = jnp.where(lanes, x_new, x)
        return i + 1, x_new, lo, hi, x_new - x

    edge = jnp.full_like(lam, 1.0 - 1e-12)
    _, x, _, _, step = lax.while_loop(cond, body, (0, jnp.zeros_like(lam), -edge, edge, jnp.full_like(lam, jnp.inf)))
    return x, step


def minimum_time_of_flight(lam, revs, needed=None):
    """(x, T) of the minimum non-dimensional time of flight for `revs` >= 1 (a number or one per lane), by
    Halley's iteration on dT/dx = 0 from x = 0. Lanes where `needed` is False are not iterated: their x stays 0.

    For lambda near -1 Halley's steps from 0 can overshoot to the edge of the domain: the lanes that end
    there or have not converged are solved again with a bracketed iteration (`_halley_tmin`), a loop that
    costs nothing while no lane needs it."""
    needed = jnp.ones(jnp.shape(lam), bool) if needed is None else needed
    x, step = _halley_tmin(lam, revs, needed, bracketed=False)
    retry = needed & ((jnp.abs(x) > 1.0 - 1e-9) | ~(jnp.abs(step) <= _HALLEY_STOP))
    x = jnp.where(retry, _halley_tmin(lam, revs, retry, bracketed=True)[0], x)
    return x, time_of_flight(x, lam, revs)
