"""Anomalies: mean, eccentric (ellipse), hyperbolic (hyperbola) and true, both ways; flight path angle.

All angles in radians, element-wise on arrays of any shape. Kepler's equation is solved by bounded
Newton iterations; its derivatives come from the implicit function theorem, not from the iterations.
"""
from __future__ import annotations

import jax.numpy as jnp
from jax import lax

from ._array import f64, implicit_root

_MAX_NEWTON = 60
_TOL = 1e-15


def _newton(residual, derivative, x0, *params):
    """Newton's method until the step is below _TOL*(1+|x|) or _MAX_NEWTON steps (bounded lax loop)."""

    def cond(carry):
        i, _, step = carry
        return (i < _MAX_NEWTON) & jnp.any(jnp.abs(step) > _TOL * (1.0 + jnp.abs(carry[1])))

    def body(carry):
        i, x, _ = carry
        step = residual(x, *params) / derivative(x, *params)
        return i + 1, x - step, step

    _, x, _ = lax.while_loop(cond, body, (0, x0, jnp.full_like(x0, jnp.inf)))
    return x


def _kepler_ellipse_residual(E, M, e):
    return E - e * jnp.sin(E) - M


def _solve_kepler_ellipse(M, e):
    # Reduce M to [-pi, pi] and start at M + e*sign(M) (Vallado, Algorithm 2): Newton then converges
    # monotonically for every e < 1.
    turns = jnp.round(M / (2 * jnp.pi))
    m = M - 2 * jnp.pi * turns
    E0 = m + e * jnp.sign(m)
    E = _newton(_kepler_ellipse_residual, lambda E, m, e: 1.0 - e * jnp.cos(E), E0, m, e)
    return E + 2 * jnp.pi * turns


_kepler_ellipse = implicit_root(_kepler_ellipse_residual, _solve_kepler_ellipse)


def _kepler_hyperbola_residual(H, M, e):
    return e * jnp.sinh(H) - H - M


def _solve_kepler_hyperbola(M, e):
    # Start on the asymptotic branch H ~ sign(M) ln(2|M|/e + 1.8), which keeps Newton on the convex side.
    H0 = jnp.sign(M) * jnp.log(2.0 * jnp.abs(M) / e + 1.8)
    return _newton(_kepler_hyperbola_residual, lambda H, M, e: e * jnp.cosh(H) - 1.0, H0, M, e)


_kepler_hyperbola = implicit_root(_kepler_hyperbola_residual, _solve_kepler_hyperbola)


def mean_to_eccentric(M, e):
    """Eccentric anomaly E from mean anomaly M (Kepler's equation M = E - e sin E), 0 <= e < 1.

    Args:
        M: mean anomalies (rad), any shape; broadcast with e.
        e: eccentricities.

    Returns:
        E (rad), continuous in M (not wrapped); NaN where e is not in [0, 1). Differentiable (implicit
        function theorem on Kepler's equation)."""
    M, e = jnp.broadcast_arrays(f64(M), f64(e))
    ok = (e >= 0.0) & (e < 1.0)
    E = _kepler_ellipse(M, jnp.where(ok, e, 0.5))
    return jnp.where(ok, E, jnp.nan)


def mean_to_hyperbolic(M, e):
    """Hyperbolic anomaly H from mean anomaly M = e sinh H - H.

    Args:
        M: mean anomalies (rad), any shape; broadcast with e.
        e: eccentricities, > 1.

    Returns:
        H (rad); NaN where e <= 1."""
    M, e = jnp.broadcast_arrays(f64(M), f64(e))
    ok = e > 1.0
    H = _kepler_hyperbola(M, jnp.where(ok, e, 2.0))
    return jnp.where(ok, H, jnp.nan)


def eccentric_to_mean(E, e):
    """Mean anomaly M = E - e sin E (rad) from eccentric anomaly E (rad), element-wise."""
    return f64(E) - f64(e) * jnp.sin(E)


def hyperbolic_to_mean(H, e):
    """Mean anomaly M = e sinh H - H (rad) from hyperbolic anomaly H (rad), element-wise."""
    return f64(e) * jnp.sinh(H) - f64(H)


def eccentric_to_true(E, e):
    """True anomaly (rad, in (-pi, pi]) from eccentric anomaly E (rad), 0 <= e < 1, element-wise."""
    E, e = f64(E), f64(e)
    return jnp.arctan2(jnp.sqrt(1.0 - e * e) * jnp.sin(E), jnp.cos(E) - e)


def true_to_eccentric(nu, e):
    """Eccentric anomaly (rad, in (-pi, pi]) from true anomaly nu (rad), 0 <= e < 1, element-wise."""
    nu, e = f64(nu), f64(e)
    return jnp.arctan2(jnp.sqrt(1.0 - e * e) * jnp.sin(nu), e + jnp.cos(nu))


def hyperbolic_to_true(H, e):
    """True anomaly (rad, within the asymptotes) from hyperbolic anomaly H (rad), e > 1, element-wise."""
    H, e = f64(H), f64(e)
    return 2.0 * jnp.arctan(jnp.sqrt((e + 1.0) / (e - 1.0)) * jnp.tanh(H / 2.0))


def true_to_hyperbolic(nu, e):
    """Hyperbolic anomaly (rad) from true anomaly nu (rad), e > 1, element-wise; NaN beyond the asymptotes
    (|nu| >= arccos(-1/e))."""
    nu, e = f64(nu), f64(e)
    return 2.0 * jnp.arctanh(jnp.sqrt((e - 1.0) / (e + 1.0)) * jnp.tan(nu / 2.0))


def mean_to_true(M, e):
    """True anomaly from mean anomaly for an ellipse (e < 1) or a hyperbola (e > 1).

    Args:
        M: mean anomalies (rad), any shape; broadcast with e.
        e: eccentricities, >= 0.

    Returns:
        nu (rad): for ellipses continuous with M (the whole turns of M kept), for hyperbolas within the
        asymptotes. NaN for parabolas (e == 1): propagate them with `kepler` (universal variables)."""
    M, e = jnp.broadcast_arrays(f64(M), f64(e))
    ell = e < 1.0
    nu_ell = eccentric_to_true(mean_to_eccentric(M, jnp.where(ell, e, 0.5)), jnp.where(ell, e, 0.5))
    # keep nu continuous with M for ellipses: add the whole turns that E carried
    nu_ell = nu_ell + 2 * jnp.pi * jnp.round((M - nu_ell) / (2 * jnp.pi))
    hyp = e > 1.0
    nu_hyp = hyperbolic_to_true(mean_to_hyperbolic(M, jnp.where(hyp, e, 2.0)), jnp.where(hyp, e, 2.0))
    return jnp.where(ell, nu_ell, jnp.where(hyp, nu_hyp, jnp.nan))


def true_to_mean(nu, e):
    """Mean anomaly from true anomaly for an ellipse or a hyperbola.

    Args:
        nu: true anomalies (rad), any shape; broadcast with e.
        e: eccentricities, >= 0.

    Returns:
        M (rad): in (-pi, pi] for ellipses; for hyperbolas NaN beyond the asymptotes; NaN for e == 1."""
    nu, e = jnp.broadcast_arrays(f64(nu), f64(e))
    ell = e < 1.0
    e_ell = jnp.where(ell, e, 0.5)
    M_ell = eccentric_to_mean(true_to_eccentric(nu, e_ell), e_ell)
    hyp = e > 1.0
    e_hyp = jnp.where(hyp, e, 2.0)
    M_hyp = hyperbolic_to_mean(true_to_hyperbolic(nu, e_hyp), e_hyp)
    return jnp.where(ell, M_ell, jnp.where(hyp, M_hyp, jnp.nan))


def flight_path_angle(nu, e):
    """Flight path angle: the angle of the velocity above the local horizontal, for any conic.

    Args:
        nu: true anomalies (rad), any shape; broadcast with e.
        e: eccentricities, >= 0.

    Returns:
        gamma (rad) in (-pi/2, pi/2): positive while the radius grows (0 at periapsis), from
        tan(gamma) = e sin(nu) / (1 + e cos(nu))."""
    nu, e = f64(nu), f64(e)
    return jnp.arctan2(e * jnp.sin(nu), 1.0 + e * jnp.cos(nu))
