"""The root x of T(x; lambda, revs) = T*: initial guesses, Householder's iterations (the whole batch, then
the lanes still moving), the bracketed retry of multi-revolution roots, and the implicit derivative of x."""
from __future__ import annotations

from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .fastmath import acos_acosh, exp2_guess, log2_guess
from .tof import dtof_dx, is_multi, minimum_time_of_flight, time_of_flight, tof_derivatives, y_of_x

_MAX_HOUSEHOLDER = 20
# Householder steps on the whole batch (revs = 0, revs >= 1), then the tail on the lanes still moving
_FULL_STEPS = (2, 3)
# the tail: (fraction of the batch, at least this many lanes), see `_householder`
TAIL = (1 / 8, 64)
# Stop once every step is below this: Izzo's tolerances (1e-5 for revs = 0, 1e-8 for revs >= 1); the
# iteration is cubic, so the error left after such a step is below 1e-14 (checked against pykep).
_X_STOP = (1e-5, 1e-8)
# the bracketed retry of multi-revolution roots (`_bracketed_retry`): at most this many steps (bisection
# halves a bracket of width 1 to 1e-15 in 50), until a step with T within 1e-9 of its target, or the
# bracket, is below _BRACKETED_STOP
_BRACKETED_STEPS, _BRACKETED_STOP = 80, 1e-13


def explicitly_sharded(a):
    spec = getattr(getattr(jax.typeof(a), "sharding", None), "spec", None)
    return spec is not None and any(axis is not None for axis in spec)


def _householder_step(x, lam, T_target, revs):
    """One Householder step; returns (x_new, dx), with dx = inf where the step was not a root step
    (not finite, or cut short by the domain edge: that catches lanes pinned there with no root)."""
    upper = 1.0 - 1e-15 if is_multi(revs) else jnp.inf  # multi-revolution solutions are ellipses: x < 1
    T = time_of_flight(x, lam, revs)
    f = T - T_target
    d1, d2, d3 = tof_derivatives(x, T, lam)
    num = f * (d1 * d1 - 0.5 * f * d2)
    den = d1 * (d1 * d1 - f * d2) + d3 * f * f / 6.0
    dx = num / den
    finite = jnp.isfinite(dx)
    x_new = jnp.where(finite, jnp.clip(x - dx, -1.0 + 1e-15, upper), x)
    return x_new, jnp.where(finite & (x_new == x - dx), dx, jnp.inf)


def _tail_loop(lam, T_target, revs, stop):
    """(body, cond) of a while loop over (i, x, dx) that steps every lane for the first _FULL_STEPS
    steps, then only the lanes whose last step was not below `stop` (settled lanes keep their value
    bit for bit)."""
    full = _FULL_STEPS[is_multi(revs)]

    def cond(carry):
        i, _, dx = carry
        return (i < _MAX_HOUSEHOLDER) & ((i < full) | jnp.any(~(jnp.abs(dx) <= stop)))

    def body(carry):
        i, x, dx = carry
        x_new, dx_new = _householder_step(x, lam, T_target, revs)
        done = (jnp.abs(dx) <= stop) & (i >= full)
        return i + 1, jnp.where(done, x, x_new), jnp.where(done, dx, dx_new)
    return body, cond


def _householder(x0, lam, T_target, revs, tail=TAIL):
    """Householder iterations until every lane's last step is below its stop tolerance; (x, converged).

    From Izzo's guesses _FULL_STEPS steps settle all but a few per cent of the lanes, so those
    steps run on the whole batch and the rest only on the lanes still moving, gathered into a block of
    `tail` = (fraction of the batch, at least this many lanes): the batch pays about one pass less than
    iterating everyone until the slowest lane is done. Should more lanes be moving than the block holds, a last loop over the whole
    batch finishes them (never entered in practice; under vmap it costs nothing while not entered). For
    revs = 0 the tail is skipped where no lane is moving, the usual case."""
    multi = is_multi(revs)
    stop = _X_STOP[multi]
    x, dx = x0, jnp.full_like(x0, jnp.inf)
    n = x.size
    k = min(n, max(tail[1], int(n * tail[0])))
    if k == n or explicitly_sharded(x):  # a small batch, one candidate's arcs under vmap, or shards:
        body, cond = _tail_loop(lam, T_target, revs, stop)  # no gathering, and one copy of the step to compile
        _, x, dx = lax.while_loop(cond, body, (0, x, dx))
        return x, jnp.abs(dx) <= stop
    for _ in range(_FULL_STEPS[multi]):  # unrolled: faster than a fori_loop
        x, dx = _householder_step(x, lam, T_target, revs)
    shape = x.shape
    x, dx, lam_f, T_f = (a.reshape(-1) for a in (x, dx, lam, T_target))
    per_lane = jnp.ndim(revs) > 0
    revs_f = jnp.broadcast_to(revs, shape).reshape(-1) if per_lane else revs
    moving = ~(jnp.abs(dx) <= stop)

    def tail(x, dx):
        # indices of the moving lanes, in order, padded with n (out of range: dropped when scattering
        # back); an int32 cumulative sum and one scatter cost 2/3 of jnp.nonzero on the CPU
        slot = jnp.cumsum(moving.astype(jnp.int32)) - 1
        idx = jnp.full((k,), n, jnp.int32).at[jnp.where(moving, slot, k)].set(jnp.arange(n, dtype=jnp.int32), mode="drop")
        take = lambda a: a.at[idx].get(mode="fill", fill_value=0.5)
        xs, dxs, lam_s, T_s = take(x), take(dx), take(lam_f), take(T_f)
        revs_s = jnp.maximum(take(revs_f), 1.0) if per_lane else revs  # padded slots: any valid number
        dxs = jnp.where(idx < n, dxs, 0.0)
        body, cond = _tail_loop(lam_s, T_s, revs_s, stop)
        _, xs, dxs = lax.while_loop(cond, body, (_FULL_STEPS[multi], xs, dxs))
        x = x.at[idx].set(xs, mode="drop")
        dx = dx.at[idx].set(dxs, mode="drop")
        overflow = jnp.sum(moving) > k
        body, cond = _tail_loop(lam_f, T_f, revs_f, stop)
        _, x, dx = lax.while_loop(lambda c: overflow & cond(c), body, (_FULL_STEPS[multi], x, dx))
        return x, dx

    if multi:  # a few per cent of the lanes are still moving after the full steps
        x, dx = tail(x, dx)
    else:  # usually none is, and gathering them would cost a good part of the roots' time
        x, dx = lax.cond(jnp.any(moving), tail, lambda x, dx: (x, dx), x, dx)
    return x.reshape(shape), (jnp.abs(dx) <= stop).reshape(shape)


def _bracketed_retry(x, converged, lam, T_target, split, right, revs):
    """Safeguarded Newton iterations on the lanes Householder's steps left unconverged or on the other
    branch's side of `split` (revs >= 1); (x, converged).

    T(x) is monotonic on each branch's interval: decreasing on (-1, split) (left), increasing on (split, 1)
    (right), split = x_min where T_min was computed and 0 elsewhere (there T >= T(0), so the left root is
    at most 0 and the right one at least 0, whichever side of 0 x_min lies). Each step narrows a bracket
    of the root, starting from its middle; a Newton step that would leave it, or that follows a step which
    did not halve it, is replaced by bisection (so the bracket at least halves every two steps: Newton's
    steps crawl near the ends, where T grows as (1 -+ x)^(-3/2)). Householder's steps need this only next
    to the near-kink of y = sqrt(1 - lambda^2 (1 - x^2)) at x = 0 for |lambda| within about 1e-6 of 1 (a few
    metres between r1 and r2, one revolution or more), where they cross it: on a grid there, 1,198 of
    240,000 left-branch lanes found no root and 73,086 found the right branch's. A loop that costs
    nothing while no lane needs it."""
    retry = ~converged | jnp.where(right, x < split, x > split)
    lo, hi = jnp.where(right, split, -1.0), jnp.where(right, 1.0, split)
    x = jnp.where(retry, 0.5 * (lo + hi), x)

    def cond(carry):
        i, *_, done = carry
        return (i < _BRACKETED_STEPS) & jnp.any(retry & ~done)

    def body(carry):
        i, x, lo, hi, bisect, _ = carry
        T = time_of_flight(x, lam, revs)
        f = T - T_target
        d1 = tof_derivatives(x, T, lam)[0]
        width = hi - lo
        root_above = (f > 0) != right  # T decreases on the left branch's interval, increases on the right's
        lo, hi = jnp.where(root_above, x, lo), jnp.where(root_above, hi, x)
        newton = x - f / jnp.where(d1 != 0, d1, 1.0)
        use_newton = ~bisect & (d1 != 0) & (newton > lo) & (newton < hi)  # False where not finite
        x_new = jnp.where(retry, jnp.where(use_newton, newton, 0.5 * (lo + hi)), x)
        done = ((jnp.abs(x_new - x) <= _BRACKETED_STOP) & (jnp.abs(f) <= 1e-9 * T_target)) | (hi - lo <= _BRACKETED_STOP)
        return i + 1, x_new, lo, hi, hi - lo > 0.5 * width, done

    start = (0, x, lo, hi, jnp.zeros_like(retry), ~retry)
    _, x, _, _, _, done = lax.while_loop(cond, body, start)
    return x, jnp.where(retry, done, converged)


# the long-transfer guess's constant: T -> pi / (2 (1 + x))^(3/2) as x -> -1
_LONG_K = np.pi / 2.0**1.5
# below (1 + _NEAR_MIN) T_min the multi-revolution guess starts from the parabola at the minimum of T
_NEAR_MIN = 0.1


def _initial_guess(lam, T, revs, right, minimum=None):
    """x0 for the Householder iteration. minimum (revs >= 1): (x_min, T_min, known) of `minimum_time_of_flight`,
    known where it was computed: within _NEAR_MIN of T_min the two roots straddle x_min, and the
    paper's guesses can start on the wrong side of it (or on the flat bottom, where the iteration stalls),
    so there the guess is x_min -+ sqrt(2 (T - T_min) / T''(x_min)), the roots of the parabola at the minimum."""
    if not is_multi(revs):
        # T0 = T(x = 0) = arccos(lambda) + lambda sqrt(1 - lambda^2)
        w = jnp.sqrt((1.0 - lam) * (1.0 + lam))
        T0 = acos_acosh(lam, w, True) + lam * w
        T1 = 2.0 / 3.0 * (1.0 - lam**3)
        # long (T >= T0): (k / (T - T0 + k))^(2/3) - 1 with k = pi / 2^(3/2), our form (see below);
        # middle (corrected form): exp(ln 2 ln(T/T0) / ln(T1/T0)) - 1 = 2^(L / L1) - 1 with L = log2(T/T0),
        # L1 = log2(T1/T0); short (T < T1, so lambda < 1): 5/2 T1 (T1 - T) / (T (1 - lambda^5)) + 1.
        # The paper's long guess (T0/T)^(2/3) - 1 puts x0 near -1 when T0 is small (lambda near 1: transfer
        # angles of a degree or less), far below the root, and Householder's steps from there diverge. Ours
        # is exact at T = T0 (x = 0) and follows T ~ pi / (2 (1 + x))^(3/2), the limit x -> -1 for every lambda.
        inv_t0 = 1.0 / T0
        long = T >= T0
        L = log2_guess(jnp.where(long, 1.0 + (T - T0) * (1.0 / _LONG_K), T * inv_t0))
        L1 = log2_guess(jnp.where(T1 != T0, T1 * inv_t0, 2.0))
        x_smooth = exp2_guess(jnp.where(long, -2.0 / 3.0 * L, L / L1)) - 1.0
        one_minus_l5 = 1.0 - lam**5
        x_short = 2.5 * T1 * (T1 - T) / (T * jnp.where(one_minus_l5 != 0, one_minus_l5, 1.0)) + 1.0
        return jnp.where(T < T1, x_short, x_smooth)
    q = jnp.where(right, 8.0 * T / (revs * jnp.pi), (revs * jnp.pi + jnp.pi) / (8.0 * T)) ** (2.0 / 3.0)
    x0 = (q - 1.0) / (q + 1.0)
    if minimum is None:
        return x0
    x_min, t_min, known = minimum
    d2 = tof_derivatives(x_min, t_min, lam)[1]
    near = known & (T < (1.0 + _NEAR_MIN) * t_min) & (d2 > 0)
    half_width = jnp.sqrt(jnp.where(near, 2.0 * (T - t_min) / jnp.where(near, d2, 1.0), 0.0))
    return jnp.where(near, x_min + jnp.where(right, half_width, -half_width), x0)


def root_tangent(x, lam, T, dlam, dT, revs):
    """dx of the root of T(x, lambda) = T* (implicit function theorem): (dT* - dT/dlambda dlambda) / (dT/dx),
    with dT/dlambda = -2 lambda^2 / y and dT/dx from `dtof_dx` (T* stands in for T(x) at the root)."""
    y = y_of_x(x, lam)
    dtdlam = -2.0 * lam * lam / jnp.where(y > 0, y, 1.0)
    dtdx = dtof_dx(x, T, lam, revs)
    return (dT - dtdlam * dlam) / jnp.where(dtdx != 0, dtdx, 1.0)


@lru_cache(maxsize=None)
def _x_solver(multi: bool, tail=TAIL):
    """(x, converged)(lambda, T, x0, split, right, revs) for `revs` revolutions (0 unless `multi`: then one
    number, or one per lane, traced or not), from the initial guess x0, on the
    branch `right` whose interval ends at `split` (see `_bracketed_retry`); x is differentiated by the
    implicit function theorem on T(x, lambda) = T*, with both partial derivatives in closed form: dT/dx as
    `dtof_dx`, and dT/dlambda = -2 lambda^2 / y (from Lancaster's form, cos psi = x y + lambda (1 - x^2),
    sin psi = sqrt(1 - x^2) (y - lambda x); the same for every revs), so a derivative costs a few
    operations instead of a pass through T. The solver itself is never differentiated."""

    @jax.custom_jvp
    def solve(lam, T, x0, split, right, revs):
        revs = revs if multi else 0
        x, converged = _householder(x0, lam, T, revs, tail)
        if not multi:  # T(x) is monotonic over the whole domain, and every lane converges (tested)
            return x, converged
        return _bracketed_retry(x, converged, lam, T, split, right, revs)

    @solve.defjvp
    def solve_jvp(primals, tangents):
        lam, T, x0, split, right, revs = primals
        dlam, dT = tangents[:2]  # the root does not depend on where the iteration starts
        x, converged = solve(lam, T, x0, split, right, revs)
        dx = root_tangent(x, lam, T, dlam, dT, revs if multi else 0)
        return (x, converged), (dx, np.zeros(np.shape(converged), dtype=jax.dtypes.float0))

    return solve


def well_posed(ok, lam, T, revs):
    """lambda and T where ok, a well-posed dummy problem elsewhere (lambda = 0.5, T = 10 + 10 revs): lanes
    without a solution still go through the iterations and the derivative, whose masked values must stay
    finite."""
    return jnp.where(ok, lam, 0.5), jnp.where(ok, T, 10.0 + 10.0 * revs)


def root(lam, T, ok, right, revs, tail=TAIL):
    """(x, ok): the root x where ok (0 elsewhere), and ok also False where revs is too high for T or no
    root was found. revs: 0, or see `is_multi` (a lane whose revs is not a whole number >= 1 is not ok).
    `tail`: how many lanes Householder's last steps gather (`_householder`)."""
    minimum, split = None, jnp.zeros_like(lam)
    multi = is_multi(revs)
    if multi:
        if not isinstance(revs, (int, np.integer)):
            revs = jnp.asarray(revs, lam.dtype)
            whole = (revs >= 1) & (revs == jnp.round(revs))
            ok = ok & whole
            revs = jnp.where(whole, revs, 1.0)  # a valid number where not ok: the masked lanes stay finite
        # a solution exists where T >= T_min; T(x = 0) >= T_min, so T_min is needed only below T(0)
        needed = T < time_of_flight(jnp.zeros_like(lam), lam, revs)
        x_min, t_min = minimum_time_of_flight(lam, revs, needed=needed)
        ok = ok & (T >= t_min)
        split = x_min  # 0 where T_min was not needed
        minimum = (x_min, t_min, needed & ok)
    lam_s, T_s = well_posed(ok, lam, T, revs)
    x0 = _initial_guess(lam_s, T_s, revs, right, minimum)
    solve = _x_solver(multi, tuple(tail))
    x, converged = solve(lam_s, T_s, x0, jnp.where(ok, split, 0.0), jnp.broadcast_to(right, jnp.shape(lam)),
                         revs if multi else jnp.zeros(()))
    ok = ok & converged & jnp.isfinite(x)
    return jnp.where(ok, x, 0.0), ok
