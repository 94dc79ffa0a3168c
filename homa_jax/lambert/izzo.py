"""Lambert's problem by Izzo's method (Izzo 2015, "Revisiting Lambert's problem", CMDA 121; arXiv 1403.2705).

Written on arrays of any leading shape, with bounded `lax` loops and `jnp.where` branches, so that one
jitted call solves a whole population. Variables follow the paper: lambda (geometry), x (the unknown),
y = sqrt(1 - lambda^2 (1 - x^2)), non-dimensional time T = sqrt(2 mu / s^3) tof.

Time of flight T(x): Lancaster's closed form away from the parabola, Battin's hypergeometric series where
its argument S1 is small (near x = 1, and for lambda near 1 where the closed form cancels). Roots by
Householder's third-order iteration from the paper's initial guesses, with the middle-region guess in
its corrected form x0 = exp(ln 2 ln(T/T0) / ln(T1/T0)) - 1 (poliastro issue 1362) and our own guess for
long transfers (T >= T0), which stays good for lambda near 1 (see `_initial_guess`). For revs >= 1 a
solution exists only when T >= T_min(revs); T_min is found by Halley's iteration on dT/dx = 0.

Derivatives: one rule for the whole solver (`_lambert_jvp`): the implicit function theorem on
T(x, lambda) - T* = 0 with closed-form partial derivatives, then the velocities as scalar coefficients
of r1 and r2, so forward and reverse mode are exact wherever the solver converged and the iterations
are never differentiated. `roots._x_solver` carries the same theorem, so that the rule itself can be
differentiated (second derivatives).

Modules: `tof` (T(x) and T_min), `roots` (guesses and iterations for x), `fastmath` (the elementary
functions they use), `blocking` (how large batches are cut up), and here the geometry, the velocities
and the derivative rule.
"""
from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from .blocking import BLOCKING as BLOCKING, Blocking as Blocking, in_parts, map_in_blocks, root_in_blocks
from .roots import explicitly_sharded, root_tangent, well_posed
from .tof import is_multi, y_of_x

def _norm3(x, y, z):
    sq = x * x + y * y + z * z
    return jnp.where(sq > 0, jnp.sqrt(jnp.where(sq > 0, sq, 1.0)), 0.0)


def _cross3(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _geometry(p1, p2, tof, mu, prograde):
    """The scalars of the geometry per lane, from the components p1, p2 of r1 and r2: lambda, T and ok
    (before a root is sought), and what the velocities need.

    Written on the raw components of r1 and r2 and a few scalars per lane, without normalised vectors:
    XLA keeps each expensive intermediate with several users in memory, so the fewer of them, the fewer
    passes over memory."""
    r1n, r2n = _norm3(*p1), _norm3(*p2)
    c = _norm3(*(b - a for a, b in zip(p1, p2)))
    s = 0.5 * (r1n + r2n + c)
    good_r = (r1n > 0) & (r2n > 0)
    r1n_s, r2n_s = jnp.where(good_r, r1n, 1.0), jnp.where(good_r, r2n, 1.0)
    h = _cross3(p1, p2)
    hn = _norm3(*h)  # r1 r2 sin(theta), theta the shorter way round
    planar = hn > 1e-12 * r1n_s * r2n_s  # below this the transfer plane is undefined (0 or 180 degrees)
    s_safe = jnp.where(good_r & (s > 0), s, 1.0)
    # lambda = sqrt(r1 r2) cos(theta/2) / s = |r2 r1_vec + r1 r2_vec| / (2 s sqrt(r1 r2)): unlike 1 - c/s this
    # keeps full relative precision near 180 degrees, where v1 is most sensitive to lambda
    bisector = _norm3(*(a * r2n_s + b * r1n_s for a, b in zip(p1, p2)))
    lam = jnp.clip(bisector / (2.0 * s_safe * jnp.sqrt(r1n_s * r2n_s)), 0.0, 1.0)
    # transfer angle > 180 deg for the asked direction of motion: negative lambda, reversed tangents
    flip = jnp.where(prograde, h[2] < 0, h[2] >= 0)
    sign = jnp.where(flip, -1.0, 1.0)
    valid_tof = tof > 0
    T = jnp.sqrt(2.0 * mu / s_safe**3) * jnp.where(valid_tof, tof, 1.0)
    return dict(lam=sign * lam, T=T, ok=good_r & planar & valid_tof, r1n=r1n_s, r2n=r2n_s,
                c=jnp.where(c > 0, c, 1.0), s=s_safe, sign=sign, hn=jnp.where(planar, hn, 1.0), h=h)


def _velocities(x, ok, g, p1, p2, mu):
    """The components of v1 and v2 from the root x and the geometry g (NaN where not ok)."""
    wr1, wr2, vt = _speeds(x, g["lam"], g["r1n"], g["r2n"], g["c"], g["s"], mu, g["sign"])
    inv_r1, inv_r2 = 1.0 / g["r1n"], 1.0 / g["r2n"]  # reciprocals once: divisions cost more than products
    inv_r1_2, inv_r2_2 = inv_r1 * inv_r1, inv_r2 * inv_r2
    # v = vr ir + vt (ih x ir) = (vr / r) r_vec + vt / (r^2 |h|) (h x r_vec), h = r1_vec x r2_vec: the tangent as a
    # cross product with r_vec stays exactly perpendicular to it near 180 degrees, where h is poorly determined
    # (an error in h then only tilts the plane instead of leaking into the radial velocity)
    vt_h = vt / g["hn"]
    a1, b1 = jnp.where(ok, wr1 * inv_r1_2, jnp.nan), jnp.where(ok, vt_h * inv_r1_2, jnp.nan)
    a2, b2 = jnp.where(ok, wr2 * inv_r2_2, jnp.nan), jnp.where(ok, vt_h * inv_r2_2, jnp.nan)
    h = g["h"]
    return (tuple(a1 * a + b1 * t for a, t in zip(p1, _cross3(h, p1))),
            tuple(a2 * b + b2 * t for b, t in zip(p2, _cross3(h, p2))))


def _speeds(x, lam, r1n, r2n, c, s, mu, sign):
    """(r1 vr1, r2 vr2, vt) from the root x: Izzo's radial speeds at r1 and r2 times the radii, and the
    transverse speeds times the radii (vt1 = vt / r1, vt2 = vt / r2)."""
    y = y_of_x(x, lam)
    gamma = jnp.sqrt(mu * s / 2.0)
    rho = (r1n - r2n) / c
    sigma = jnp.sqrt(jnp.maximum(1.0 - rho * rho, 0.0))
    radial, skew = lam * y - x, rho * (lam * y + x)
    return gamma * (radial - skew), -gamma * (radial + skew), sign * gamma * sigma * (y + lam * x)


def _velocity_coefficients(x, lam, r1n, r2n, c, cos_t, sin_t, mu, sign):
    """(a1, b1, a2, b2) with v1 = a1 r1 + b1 r2 and v2 = a2 r1 + b2 r2: the solution as scalar functions of
    the scalars of the geometry, so that its derivative needs no vector algebra. It uses the in-plane
    tangents ih x ir1 = (ir2 - cos(theta) ir1) / sin(theta), ih x ir2 = (cos(theta) ir2 - ir1) / sin(theta)."""
    wr1, wr2, vt = _speeds(x, lam, r1n, r2n, c, 0.5 * (r1n + r2n + c), mu, sign)
    vr1, vr2, vt1, vt2 = wr1 / r1n, wr2 / r2n, vt / r1n, vt / r2n
    cot, csc = cos_t / sin_t, 1.0 / sin_t
    return (vr1 - vt1 * cot) / r1n, vt1 * csc / r2n, -vt2 * csc / r1n, (vr2 + vt2 * cot) / r2n


def _components(r):
    return tuple(r[..., k] for k in range(3))


# the scalars of a solution that its derivative needs
_Q = ("x", "lam", "T", "r1n", "r2n", "c", "s", "hn", "sign")


def _solve_lanes(r1, r2, tof, mu, prograde, right, revs, blocking):
    """(v1, v2, ok) and the scalars the derivative rule needs, for a flat batch (or any batch up to
    `blocking.block` lanes): the geometry and the velocities on the whole of it, the roots block by block."""
    p1, p2 = _components(r1), _components(r2)
    g = _geometry(p1, p2, tof, mu, prograde)
    x, ok = root_in_blocks(g["lam"], g["T"], g["ok"], right, revs, blocking)
    # the dummy problem where there is no solution is set here, not returned by the loop over the blocks
    # (8 MB less at 10^6)
    lam, T = well_posed(ok, g["lam"], g["T"], revs)
    g.update(x=x, lam=lam, T=T)
    v1, v2 = _velocities(x, ok, g, p1, p2, mu)
    return (jnp.stack(v1, axis=-1), jnp.stack(v2, axis=-1), ok), {k: g[k] for k in _Q}


def _solve_in_blocks(r1, r2, tof, mu, prograde, right, revs, multi, blocking, tangents=None):
    """(v1, v2, ok) for a batch of any shape (see `lambert_izzo`), and with tangents = (dr1, dr2, dtof, dmu)
    also their (dv1, dv2) (`_tangents_in_blocks`).

    Above `blocking.block` lanes the batch is solved in independent parts (`blocking.in_parts`, `_solve_lanes`
    each). Each part also computes its own tangents: computed on the whole batch from the parts'
    concatenated scalars, the loops that assemble dv1 and dv2 were not vectorised. revs is an array (one
    number or one per lane) where `multi`, ignored where not."""

    def solve(r1, r2, tof, mu, prograde, right, revs, *tangents):
        revs = revs if multi else 0
        out, q = _solve_lanes(r1, r2, tof, mu, prograde, right, revs, blocking)
        if not tangents:
            return out
        # the derivative rule needs only which solver it was (`root_tangent`), not the number of revolutions
        return out, _tangents_in_blocks(q, out[2], r1, r2, tof, mu, *tangents, int(multi), blocking.tangent_block)

    return in_parts(solve, [r1, r2, tof, mu, prograde, right, revs] + list(tangents or ()), tof, blocking.block)


@partial(jax.custom_jvp, nondiff_argnums=(7, 8))
def _lambert(r1, r2, tof, mu, prograde, right, revs, multi, blocking):
    return _solve_in_blocks(r1, r2, tof, mu, prograde, right, revs, multi, blocking)


@_lambert.defjvp
def _lambert_jvp(multi, blocking, primals, tangents):
    """Derivative of the solution through a handful of scalars per lane (`_tangent_components`); the vector
    geometry of the forward pass is never differentiated."""
    r1, r2, tof, mu, prograde, right, revs = primals
    dr1, dr2, dtof, dmu = tangents[:4]
    (v1, v2, ok), (dv1, dv2) = _solve_in_blocks(r1, r2, tof, mu, prograde, right, revs, multi, blocking,
                                               tangents=(dr1, dr2, dtof, dmu))
    return (v1, v2, ok), (dv1, dv2, np.zeros(np.shape(ok), dtype=jax.dtypes.float0))


def _tangents_in_blocks(q, ok, r1, r2, tof, mu, dr1, dr2, dtof, dmu, revs, block):
    """(dv1, dv2) for the tangents dr1, dr2, dtof and dmu (`_tangent_components`), in blocks of `block`
    lanes under jax.checkpoint above that size."""
    shape, n = ok.shape, ok.size
    comps = [_components(a) for a in (r1, r2, dr1, dr2)]
    lanes = ([q[k] for k in _Q], ok, comps, tof, mu, dtof, dmu)
    f = lambda a: _tangent_components(dict(zip(_Q, a[0])), a[1], *a[2], *a[3:], revs)
    if n <= block or explicitly_sharded(ok):
        out = f(lanes)
    else:
        flat = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, shape).reshape(n) if jnp.ndim(a) else a, lanes)
        out = [a.reshape(shape) for a in map_in_blocks(jax.checkpoint(f), flat, block)]
    return jnp.stack(out[:3], axis=-1), jnp.stack(out[3:], axis=-1)


def _tangent_components(q, ok, p1, p2, d1, d2, tof, mu, dtof, dmu, revs):
    """The components of (dv1, dv2) from those of the tangents of r1, r2, tof and mu, given the scalars q of
    the solution: the implicit function theorem gives dx from dlambda and dT (`root_tangent`, as in
    `roots._x_solver`), and the velocities follow from `_velocity_coefficients`."""
    x, lam, T, r1n, r2n, c, s, hn = (q[k] for k in ("x", "lam", "T", "r1n", "r2n", "c", "s", "hn"))
    rr = r1n * r2n
    cos_t, sin_t = _dot3(p1, p2) / rr, hn / rr
    ih = tuple(k / hn for k in _cross3(p1, p2))
    dr1n, dr2n = _dot3(p1, d1) / r1n, _dot3(p2, d2) / r2n
    dc = _dot3(tuple(b - a for a, b in zip(p1, p2)), tuple(b - a for a, b in zip(d1, d2))) / c
    ds = 0.5 * (dr1n + dr2n + dc)
    # lambda^2 = 1 - c/s and T = sqrt(2 mu / s^3) tof
    dlam = -(dc - c / s * ds) / (2.0 * s * lam)
    tof_s = jnp.where(ok, tof, 1.0)
    dT = T * (0.5 * dmu / mu - 1.5 * ds / s + dtof / tof_s)
    dx = root_tangent(x, lam, T, dlam, dT, revs)
    # cos and sin of the transfer angle from r1 . r2 and |r1 x r2| (whose gradient is r2 x ih, ih x r1)
    drr = dr1n * r2n + r1n * dr2n
    dcos = (_dot3(d1, p2) + _dot3(p1, d2)) / rr - cos_t * drr / rr
    dsin = (_dot3(_cross3(p2, ih), d1) + _dot3(_cross3(ih, p1), d2)) / rr - sin_t * drr / rr
    coefficients = partial(_velocity_coefficients, sign=q["sign"])
    (a1, b1, a2, b2), (da1, db1, da2, db2) = jax.jvp(
        coefficients, (x, lam, r1n, r2n, c, cos_t, sin_t, mu), (dx, dlam, dr1n, dr2n, dc, dcos, dsin, dmu))
    dv1 = [jnp.where(ok, da1 * a + a1 * da + db1 * b + b1 * db, 0.0) for a, b, da, db in zip(p1, p2, d1, d2)]
    dv2 = [jnp.where(ok, da2 * a + a2 * da + db2 * b + b2 * db, 0.0) for a, b, da, db in zip(p1, p2, d1, d2)]
    return (*dv1, *dv2)


def lambert_izzo(r1, r2, tof, mu, revs=0, prograde=True, right_branch=False,
                 blocking: Blocking = BLOCKING):
    """Core solver: returns (v1, v2, ok) for arrays r1, r2 (..., 3), tof (...), broadcast together.

    revs is 0 (the zero-revolution solver), or whole numbers >= 1: an int, or an array that broadcasts
    against the batch shape, traced or not (the multi-revolution solver, one compiled program for every
    number of revolutions; a lane whose revs is not a whole number >= 1 is not ok). prograde and
    right_branch are bools, or bool arrays that broadcast likewise (one direction and branch per lane:
    several options of a transfer in one call, which compiles the solver once instead of once per option).
    `blocking` (static, a `Blocking`) sets how large batches are cut up; it changes speed and memory, not
    the solutions beyond rounding.

    ok is False (and v1, v2 are NaN) where no solution exists or the geometry is degenerate: tof <= 0,
    r1 or r2 zero, a transfer angle of exactly 0 or 180 degrees (transfer plane undefined), revs
    too high for the time of flight, or no convergence. Derivatives with respect to r1, r2, tof and mu
    (forward and reverse mode) are exact where ok; they are zero where not.

    Vectors are handled as separate component arrays: on the CPU that is faster than reductions over
    a trailing axis of 3. The tangential directions are formed as h x r with h = r1 x r2 (not as
    combinations of r1 and r2), which keeps them exactly perpendicular to r near 180 degrees, where h
    itself is poorly determined: an error in h then only tilts the plane instead of leaking into the
    radial velocity."""
    r1, r2 = jnp.broadcast_arrays(r1, r2)
    batch = r1.shape[:-1]
    tof = jnp.broadcast_to(tof, batch)
    flags = (jnp.asarray(f, bool) for f in (prograde, right_branch))
    prograde, right = (f if f.ndim == 0 else jnp.broadcast_to(f, batch) for f in flags)
    multi = is_multi(revs)
    revs = jnp.asarray(revs if multi else 0, r1.dtype)
    revs = revs if revs.ndim == 0 else jnp.broadcast_to(revs, batch)
    return _lambert(r1, r2, tof, mu, prograde, right, revs, multi, Blocking(*blocking))
