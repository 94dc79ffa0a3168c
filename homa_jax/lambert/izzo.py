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
are never differentiated. `_x_solver` carries the same theorem, so that the rule itself can be
differentiated (second derivatives).
"""
from __future__ import annotations

import math
from functools import lru_cache, partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

# Battin's series where |S1| < 0.1; Lancaster's form is within 1.4e-14 of the series for 0.1 < |S1| < 0.25
# (checked on a 3000 x 3000 grid of x and lambda)
_SERIES_S1 = 0.1
# 2F1(3, 1; 5/2; S1) on |S1| <= 0.1 as a polynomial of degree 12 (instead of 18 terms of the series):
# least-squares fit at 200 Chebyshev nodes in 40-digit arithmetic (mpmath), within 8e-17 relative there
_Q_POLY = (1.0, 1.1999999999999915, 1.3714285714285381, 1.523809523833436, 1.662337662390937,
           1.790209771107418, 1.909557077640812, 2.021890533676451, 2.1283080438813364, 2.228561187154101,
           2.325258299229419, 2.5058576748173977, 2.6052198653108287)
_MAX_HOUSEHOLDER = 20
# Householder steps on the whole batch (revs = 0, revs >= 1), then the tail on the lanes still moving
_FULL_STEPS = (2, 3)
_TAIL_FRACTION = 1 / 8
_TAIL_MIN = 64
# Batches above this many lanes are split into _SPLIT independent parts (both cores busy), and their roots
# are found block by block (lax.map): the intermediates of a block stay in the CPU caches instead of
# streaming through memory. The geometry and the velocities are not blocked: XLA does not vectorise the
# loops that read a component out of lax.map's slice of a (..., 3) array, and scalar loops cost more
# than the memory traffic saved (1.15x at 10^5 lanes, 1.01x at 10^6, 1.1x for 2 revolutions, A/B)
_BLOCK = 65536
_SPLIT = 2
# The derivative's closed-form algebra (`_tangent_components`) runs in blocks of about this many lanes
# under jax.checkpoint: a reverse-mode gradient then saves 16 numbers per lane for its backward pass (the
# scalars of `_Q`, r1, r2, tof) instead of 84 intermediates, and recomputes the rest block by block in
# the caches (a gradient at 10^5 lanes: 4.7-6.4 -> 2.8-3.3 forward passes, 50 -> 28 MB of temporaries;
# blocks of 2048 to 16384 lanes all do as well)
_TANGENT_BLOCK = 4096
# lanes of float64 per AVX register: blocks of a multiple of this many lanes start on a vector boundary
# (unaligned blocks cost 13 % at 10^6 + 1 lanes)
_ALIGN = 4
# Stop once every step is below this: Izzo's tolerances (1e-5 for revs = 0, 1e-8 for revs >= 1); the
# iteration is cubic, so the error left after such a step is below 1e-14 (checked against pykep).
_X_STOP = (1e-5, 1e-8)
# T_min: after a Halley step below _HALLEY_STOP the cubic iteration leaves x within 1e-20 of the minimum;
# at most _HALLEY_TMIN steps (plain, bracketed: room for the bisection steps)
_HALLEY_TMIN, _HALLEY_STOP = (12, 40), 1e-9
# the bracketed retry of multi-revolution roots (`_bracketed_retry`): at most this many steps (bisection
# halves a bracket of width 1 to 1e-15 in 50), until a step with T within 1e-9 of its target, or the
# bracket, is below _BRACKETED_STOP
_BRACKETED_STEPS, _BRACKETED_STOP = 80, 1e-13


def _y(x, lam):
    return jnp.sqrt(jnp.maximum(1.0 - lam * lam * (1.0 - x * x), 0.0))


def _tof_series(x, lam, y):
    """Battin's form T = (eta^3 Q + 4 lambda eta) / 2, Q = 4/3 2F1(3, 1; 5/2; S1), revs = 0."""
    eta = y - lam * x
    s1 = 0.5 * (1.0 - lam - x * eta)
    s1 = jnp.clip(s1, -_SERIES_S1, _SERIES_S1)  # the other branch is used outside; keeps this one finite
    total = _horner(_Q_POLY, s1)
    return 0.5 * (eta**3 * (4.0 / 3.0) * total + 4.0 * lam * eta)


# S(w) = sum_k w^k / (2k + 1), so that atan(t) = t S(-t^2) and atanh(t) = t S(t^2), as a polynomial of
# degree 11 on -tan(pi/8)^2 <= w <= ((sqrt 2 - 1)/(sqrt 2 + 1))^2, the range the reductions in `_psi` leave;
# least-squares fit at 200 Chebyshev nodes in 40-digit arithmetic (mpmath), within 2e-17 of S there
_S_POLY = (1.0, 0.33333333333333337, 0.19999999999986268, 0.14285714285489604, 0.1111111113905867,
           0.09090909951688965, 0.07692302173913729, 0.06666053016201537, 0.05870329711993791,
           0.05143322067301683, 0.04075271342320986, 0.020877815447283225)
_TAN_PI_8, _TAN_3PI_8 = np.sqrt(2.0) - 1.0, np.sqrt(2.0) + 1.0


def _horner(coefficients, z):
    """sum_k coefficients[k] z^k as two Horner chains evaluated side by side, the low half plus z^h times
    the high half: each Horner step waits for the one before, and the CPU overlaps two independent
    chains, so this halves the wait (Estrin's scheme, which shortens the chains as much, made solves 4-6%
    faster than one chain, same process, but lost a bit of accuracy). For |z| < 1 it is as accurate as
    one chain: the high half's rounding is scaled by |z|^h."""
    def chain(cs):
        total = cs[-1]
        for c in cs[-2::-1]:
            total = total * z + c
        return total

    h = (len(coefficients) + 1) // 2
    if h == len(coefficients):
        return chain(coefficients)
    return chain(coefficients[:h]) + lax.integer_pow(z, h) * chain(coefficients[h:])


def _mantissa_exponent(z):
    """(m, e) with z = m 2^e, m in [1/sqrt 2, sqrt 2), e as a float, for z positive and normal (other
    values give garbage, for lanes whose result is not used): the reduction for logarithms. Integer
    arithmetic on the bits, a fifth of the operations of jnp.frexp, which also handles zero, subnormals
    and infinities: subtracting the bits of sqrt(1/2) puts the exponent in the high bits and leaves a
    mantissa in [1/sqrt 2, sqrt 2)."""
    dtype = np.dtype(z.dtype)
    int_dtype = np.dtype(f"int{8 * dtype.itemsize}")
    mantissa_bits = np.finfo(dtype).nmant
    bits = lax.bitcast_convert_type(z, int_dtype)
    e = (bits - int(np.sqrt(0.5, dtype=dtype).view(int_dtype))) >> mantissa_bits
    return lax.bitcast_convert_type(bits - (e << mantissa_bits), dtype), e.astype(dtype)


def _log2_guess(z):
    """log2(z) for z > 0, within 1e-9: enough for an initial guess, at a third of the cost of jnp.log
    (log m = 2 atanh(t), t = (m - 1)/(m + 1), |t| <= 0.172, five terms of the series)."""
    m, e = _mantissa_exponent(z)
    t = (m - 1.0) / (m + 1.0)
    return e + (2.0 / np.log(2.0)) * t * _horner((1.0, 1 / 3, 1 / 5, 1 / 7, 1 / 9), t * t)


def _exp2_guess(u):
    """2^u within 2e-10 relative (|u| <= 1000): 2^n times the Taylor series of 2^f, f = u - n in [-1/2, 1/2]."""
    n = jnp.round(jnp.clip(u, -1000.0, 1000.0))
    f = (u - n) * np.log(2.0)
    scale = lax.bitcast_convert_type((n.astype(jnp.int64) + 1023) << 52, u.dtype)
    return scale * _horner(tuple(1.0 / math.factorial(k) for k in range(9)), f)


def _psi(z, w, ell):
    """arccos(z) where ell, else arccosh(z), given w = sqrt|1 - z^2|; within 5e-16 relative of both.

    A third of the cost of arctan and log1p on the CPU, and one polynomial serves both, so a batch mixing
    ellipses and hyperbolas evaluates it once: arccos z = 2 atan(u) with u = w / (1 + z), reduced by
    atan(u) = pi/4 + atan((u - 1)/(u + 1)) or pi/2 - atan(1/u), 1/u = w / (1 - z); arccosh z = log(z + w)
    = e ln 2 + 2 atanh((m - 1)/(m + 1)) with z + w = m 2^e, m in [1/sqrt 2, sqrt 2), or 2 atanh(u) below
    sqrt 2. Every case is one division num / den, and none divides by 1 + z near z = -1, where it keeps
    few correct digits, so an accurate w gives an accurate psi at both ends."""
    zp = 1.0 + z
    # strict and non-strict so that z = -1 (w = 0, 1 + z = 0) takes the pi/2 - atan(1/u) reduction: arccos(-1) = pi
    small = w < _TAN_PI_8 * zp
    large = w >= _TAN_3PI_8 * zp
    m, e = _mantissa_exponent(z + w)
    hyp_small = z + w < np.sqrt(2.0)
    use_u = jnp.where(ell, small, hyp_small)
    num = jnp.where(use_u, w, jnp.where(ell, jnp.where(large, -w, w - zp), m - 1.0))
    den = jnp.where(use_u, zp, jnp.where(ell, jnp.where(large, 1.0 - z, w + zp), m + 1.0))
    t = num / jnp.where(den != 0, den, 1.0)
    t2 = t * t
    series = _horner(_S_POLY, jnp.where(ell, -t2, t2))
    offset = jnp.where(ell, jnp.where(small, 0.0, jnp.where(large, np.pi / 2, np.pi / 4)),
                       jnp.where(hyp_small, 0.0, 0.5 * np.log(2.0) * e))
    return 2.0 * (offset + t * series)


def _tof_lancaster(x, lam, y, revs):
    """Lancaster's closed form T = [(psi + M pi)/sqrt|1 - x^2| - x + lambda y] / (1 - x^2).

    cos(psi) = x y + lambda (1 - x^2) and sin(psi) = sqrt(1 - x^2) (y - lambda x) on ellipses, cosh and
    sinh on hyperbolas (`_psi`). sin(psi) from this product, not from sqrt(1 - cos^2): near psi = 0 or pi
    (lambda near +-1) cos(psi) is within rounding of +-1 and 1 - cos^2 keeps no correct digit."""
    one_minus_x2 = 1.0 - x * x
    safe = jnp.where(jnp.abs(one_minus_x2) > 1e-12, one_minus_x2, 1e-12)
    z = x * y + lam * safe
    root = jnp.sqrt(jnp.abs(safe))
    psi = _psi(z, root * jnp.maximum(y - lam * x, 0.0), safe > 0)  # y >= |lambda x|, but for rounding
    inv = 1.0 / safe
    return ((psi + revs * jnp.pi) / root - x + lam * y) * inv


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
    inv_d = 1.0 / jnp.where(jnp.abs(one_minus_x2) > 1e-14, one_minus_x2, 1e-14)
    y = _y(x, lam)
    inv_y = 1.0 / jnp.where(y > 0, y, 1e-300)  # one division for y, y^3 and y^5
    inv_y2 = inv_y * inv_y
    l2, l3 = lam * lam, lam**3
    dT = (3.0 * T * x - 2.0 + 2.0 * l3 * x * inv_y) * inv_d
    d2T = (3.0 * T + 5.0 * x * dT + 2.0 * (1.0 - l2) * l3 * inv_y * inv_y2) * inv_d
    d3T = (7.0 * x * d2T + 8.0 * dT - 6.0 * (1.0 - l2) * l2 * l3 * x * inv_y * inv_y2 * inv_y2) * inv_d
    return dT, d2T, d3T


def _householder_step(x, lam, T_target, revs):
    """One Householder step; returns (x_new, dx), with dx = inf where the step was not a root step
    (not finite, or cut short by the domain edge: that catches lanes pinned there with no root)."""
    upper = 1.0 - 1e-15 if revs > 0 else jnp.inf  # multi-revolution solutions are ellipses: x < 1
    T = time_of_flight(x, lam, revs)
    f = T - T_target
    d1, d2, d3 = _tof_derivatives(x, T, lam)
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
    full = _FULL_STEPS[revs > 0]

    def cond(carry):
        i, _, dx = carry
        return (i < _MAX_HOUSEHOLDER) & ((i < full) | jnp.any(~(jnp.abs(dx) <= stop)))

    def body(carry):
        i, x, dx = carry
        x_new, dx_new = _householder_step(x, lam, T_target, revs)
        done = (jnp.abs(dx) <= stop) & (i >= full)
        return i + 1, jnp.where(done, x, x_new), jnp.where(done, dx, dx_new)
    return body, cond


def _householder(x0, lam, T_target, revs):
    """Householder iterations until every lane's last step is below its stop tolerance; (x, converged).

    From Izzo's guesses _FULL_STEPS[revs > 0] steps settle all but a few per cent of the lanes, so those
    steps run on the whole batch and the rest only on the lanes still moving, gathered into a block of
    _TAIL_FRACTION of the batch: the batch pays about one pass less than iterating everyone until the
    slowest lane is done. Should more lanes be moving than the block holds, a last loop over the whole
    batch finishes them (never entered in practice; under vmap it costs nothing while not entered). For
    revs = 0 the tail is skipped where no lane is moving, the usual case."""
    stop = _X_STOP[0] if revs == 0 else _X_STOP[1]
    x, dx = x0, jnp.full_like(x0, jnp.inf)
    n = x.size
    k = min(n, max(_TAIL_MIN, int(n * _TAIL_FRACTION)))
    if k == n or _explicitly_sharded(x):  # a small batch, one candidate's arcs under vmap, or shards:
        body, cond = _tail_loop(lam, T_target, revs, stop)  # no gathering, and one copy of the step to compile
        _, x, dx = lax.while_loop(cond, body, (0, x, dx))
        return x, jnp.abs(dx) <= stop
    for _ in range(_FULL_STEPS[revs > 0]):  # unrolled: 8 % faster than a fori_loop
        x, dx = _householder_step(x, lam, T_target, revs)
    shape = x.shape
    x, dx, lam_f, T_f = (a.reshape(-1) for a in (x, dx, lam, T_target))
    moving = ~(jnp.abs(dx) <= stop)

    def tail(x, dx):
        # indices of the moving lanes, in order, padded with n (out of range: dropped when scattering
        # back); an int32 cumulative sum and one scatter cost 2/3 of jnp.nonzero on the CPU
        slot = jnp.cumsum(moving.astype(jnp.int32)) - 1
        idx = jnp.full((k,), n, jnp.int32).at[jnp.where(moving, slot, k)].set(jnp.arange(n, dtype=jnp.int32), mode="drop")
        take = lambda a: a.at[idx].get(mode="fill", fill_value=0.5)
        xs, dxs, lam_s, T_s = take(x), take(dx), take(lam_f), take(T_f)
        dxs = jnp.where(idx < n, dxs, 0.0)
        body, cond = _tail_loop(lam_s, T_s, revs, stop)
        _, xs, dxs = lax.while_loop(cond, body, (_FULL_STEPS[revs > 0], xs, dxs))
        x = x.at[idx].set(xs, mode="drop")
        dx = dx.at[idx].set(dxs, mode="drop")
        overflow = jnp.sum(moving) > k
        body, cond = _tail_loop(lam_f, T_f, revs, stop)
        _, x, dx = lax.while_loop(lambda c: overflow & cond(c), body, (_FULL_STEPS[revs > 0], x, dx))
        return x, dx

    if revs > 0:  # 2-3 % of the lanes are still moving after the full steps (random transfers)
        x, dx = tail(x, dx)
    else:  # usually none is (none of 10^5 random transfers), and finding them would cost a seventh of
        # the roots' time: 1.07-1.19x faster solves at 10^5 and 10^6 (same process); for revs >= 1 the
        # test would only add its cost (2-4 %)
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
        d1 = _tof_derivatives(x, T, lam)[0]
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
    if revs == 0:
        # T0 = T(x = 0) = arccos(lambda) + lambda sqrt(1 - lambda^2)
        w = jnp.sqrt((1.0 - lam) * (1.0 + lam))
        T0 = _psi(lam, w, True) + lam * w
        T1 = 2.0 / 3.0 * (1.0 - lam**3)
        # long (T >= T0): (k / (T - T0 + k))^(2/3) - 1 with k = pi / 2^(3/2), our form (see below);
        # middle (corrected form): exp(ln 2 ln(T/T0) / ln(T1/T0)) - 1 = 2^(L / L1) - 1 with L = log2(T/T0),
        # L1 = log2(T1/T0); short (T < T1, so lambda < 1): 5/2 T1 (T1 - T) / (T (1 - lambda^5)) + 1.
        # The paper's long guess (T0/T)^(2/3) - 1 puts x0 near -1 when T0 is small (lambda near 1: transfer
        # angles of a degree or less), far below the root, and Householder's steps from there diverge. Ours
        # is exact at T = T0 (x = 0) and follows T ~ pi / (2 (1 + x))^(3/2), the limit x -> -1 for every lambda.
        inv_t0 = 1.0 / T0
        long = T >= T0
        L = _log2_guess(jnp.where(long, 1.0 + (T - T0) * (1.0 / _LONG_K), T * inv_t0))
        L1 = _log2_guess(jnp.where(T1 != T0, T1 * inv_t0, 2.0))
        x_smooth = _exp2_guess(jnp.where(long, -2.0 / 3.0 * L, L / L1)) - 1.0
        one_minus_l5 = 1.0 - lam**5
        x_short = 2.5 * T1 * (T1 - T) / (T * jnp.where(one_minus_l5 != 0, one_minus_l5, 1.0)) + 1.0
        return jnp.where(T < T1, x_short, x_smooth)
    q = jnp.where(right, 8.0 * T / (revs * jnp.pi), (revs * jnp.pi + jnp.pi) / (8.0 * T)) ** (2.0 / 3.0)
    x0 = (q - 1.0) / (q + 1.0)
    if minimum is None:
        return x0
    x_min, t_min, known = minimum
    d2 = _tof_derivatives(x_min, t_min, lam)[1]
    near = known & (T < (1.0 + _NEAR_MIN) * t_min) & (d2 > 0)
    half_width = jnp.sqrt(jnp.where(near, 2.0 * (T - t_min) / jnp.where(near, d2, 1.0), 0.0))
    return jnp.where(near, x_min + jnp.where(right, half_width, -half_width), x0)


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
        d1, d2, d3 = _tof_derivatives(x, T, lam)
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


def minimum_time_of_flight(lam, revs: int, needed=None):
    """(x, T) of the minimum non-dimensional time of flight for `revs` >= 1, by Halley's iteration on
    dT/dx = 0 from x = 0. Lanes where `needed` is False are not iterated: their x stays 0.

    For lambda near -1 Halley's steps from 0 can overshoot to the edge of the domain: the lanes that end
    there or have not converged are solved again with a bracketed iteration (`_halley_tmin`), a loop that
    costs nothing while no lane needs it."""
    needed = jnp.ones(jnp.shape(lam), bool) if needed is None else needed
    x, step = _halley_tmin(lam, revs, needed, bracketed=False)
    retry = needed & ((jnp.abs(x) > 1.0 - 1e-9) | ~(jnp.abs(step) <= _HALLEY_STOP))
    x = jnp.where(retry, _halley_tmin(lam, revs, retry, bracketed=True)[0], x)
    return x, time_of_flight(x, lam, revs)


def _dtof_dx(x, T, lam, revs):
    """dT/dx at fixed lambda: Izzo's eq. 22 from T itself, or, where Battin's series is used (around the
    parabola x = 1, where eq. 22 divides 0 by 0), the derivative of the series, a polynomial."""
    d1 = _tof_derivatives(x, T, lam)[0]
    if revs > 0:
        return d1
    y = _y(x, lam)
    eta = y - lam * x
    use_series = jnp.abs(0.5 * (1.0 - lam - x * eta)) < _SERIES_S1
    _, d_series = jax.jvp(lambda x_: _tof_series(x_, lam, _y(x_, lam)), (x,), (jnp.ones_like(x),))
    return jnp.where(use_series, d_series, d1)


def _root_tangent(x, lam, T, dlam, dT, revs):
    """dx of the root of T(x, lambda) = T* (implicit function theorem): (dT* - dT/dlambda dlambda) / (dT/dx),
    with dT/dlambda = -2 lambda^2 / y and dT/dx from `_dtof_dx` (T* stands in for T(x) at the root)."""
    y = _y(x, lam)
    dtdlam = -2.0 * lam * lam / jnp.where(y > 0, y, 1.0)
    dtdx = _dtof_dx(x, T, lam, revs)
    return (dT - dtdlam * dlam) / jnp.where(dtdx != 0, dtdx, 1.0)


@lru_cache(maxsize=None)
def _x_solver(revs: int):
    """(x, converged)(lambda, T, x0, split, right) for `revs` revolutions, from the initial guess x0, on the
    branch `right` whose interval ends at `split` (see `_bracketed_retry`); x is differentiated by the
    implicit function theorem on T(x, lambda) = T*, with both partial derivatives in closed form: dT/dx as
    `_dtof_dx`, and dT/dlambda = -2 lambda^2 / y (from Lancaster's form, cos psi = x y + lambda (1 - x^2),
    sin psi = sqrt(1 - x^2) (y - lambda x); the same for every revs), so a derivative costs a few
    operations instead of a pass through T. The solver itself is never differentiated."""

    @jax.custom_jvp
    def solve(lam, T, x0, split, right):
        x, converged = _householder(x0, lam, T, revs)
        if revs == 0:  # T(x) is monotonic over the whole domain, and every lane converges (tested)
            return x, converged
        return _bracketed_retry(x, converged, lam, T, split, right, revs)

    @solve.defjvp
    def solve_jvp(primals, tangents):
        lam, T, x0, split, right = primals
        dlam, dT = tangents[:2]  # the root does not depend on where the iteration starts
        x, converged = solve(lam, T, x0, split, right)
        dx = _root_tangent(x, lam, T, dlam, dT, revs)
        return (x, converged), (dx, np.zeros(np.shape(converged), dtype=jax.dtypes.float0))

    return solve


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


def _well_posed(ok, lam, T, revs):
    """lambda and T where ok, a well-posed dummy problem elsewhere (lambda = 0.5, T = 10 + 10 revs): lanes
    without a solution still go through the iterations and the derivative, whose masked values must stay
    finite."""
    return jnp.where(ok, lam, 0.5), jnp.where(ok, T, 10.0 + 10.0 * revs)


def _root(lam, T, ok, right, revs):
    """(x, ok): the root x where ok (0 elsewhere), and ok also False where revs is too high for T or no
    root was found."""
    minimum, split = None, jnp.zeros_like(lam)
    if revs > 0:
        # a solution exists where T >= T_min; T(x = 0) >= T_min, so T_min is needed only below T(0)
        needed = T < time_of_flight(jnp.zeros_like(lam), lam, revs)
        x_min, t_min = minimum_time_of_flight(lam, revs, needed=needed)
        ok = ok & (T >= t_min)
        split = x_min  # 0 where T_min was not needed
        minimum = (x_min, t_min, needed & ok)
    lam_s, T_s = _well_posed(ok, lam, T, revs)
    x0 = _initial_guess(lam_s, T_s, revs, right, minimum)
    x, converged = _x_solver(revs)(lam_s, T_s, x0, jnp.where(ok, split, 0.0), jnp.broadcast_to(right, jnp.shape(lam)))
    ok = ok & converged & jnp.isfinite(x)
    return jnp.where(ok, x, 0.0), ok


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
    y = _y(x, lam)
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


def _explicitly_sharded(a):
    spec = getattr(getattr(jax.typeof(a), "sharding", None), "spec", None)
    return spec is not None and any(axis is not None for axis in spec)


def _map_in_blocks(fn, lanes, block):
    """fn(lanes) for flat per-lane arrays (leaves of shape (n,); others are passed whole), in blocks of at
    most `block` lanes (padded with copies of the first lane, dropped afterwards)."""
    leaves, tree = jax.tree_util.tree_flatten(lanes)
    n = max(a.shape[0] for a in leaves if jnp.ndim(a) == 1)
    blocks = -(-n // block)
    # a few more blocks than needed where they divide the batch exactly: no padded copy of every lane then
    blocks = next((b for b in range(blocks, 2 * blocks + 1) if n % (b * _ALIGN) == 0), blocks)
    size = -(-n // (blocks * _ALIGN)) * _ALIGN  # every block starts on a vector boundary
    per_lane = [jnp.ndim(a) == 1 for a in leaves]
    pad = lambda a: jnp.concatenate([a, jnp.broadcast_to(a[:1], (blocks * size - n,))]).reshape(blocks, size)
    blocked = [pad(a) for a, p in zip(leaves, per_lane) if p]

    def body(xs):
        it = iter(xs)
        return fn(jax.tree_util.tree_unflatten(tree, [next(it) if p else a for a, p in zip(leaves, per_lane)]))
    out = lax.map(body, blocked)
    return jax.tree_util.tree_map(lambda a: a.reshape(blocks * size)[:n], out)


def _root_in_blocks(lam, T, ok, right, revs):
    """`_root` on a batch of any size: whole up to _BLOCK lanes, else in blocks (`_map_in_blocks`), so
    that the intermediates of the iterations stay in the CPU caches."""
    shape, n = lam.shape, lam.size
    if n <= _BLOCK or _explicitly_sharded(lam):  # blocks would cut across the shards of the batch
        return _root(lam, T, ok, right, revs)
    lanes = [a.reshape(n) for a in (lam, T, ok)] + [jnp.broadcast_to(right, shape).reshape(n) if jnp.ndim(right) else right]
    return tuple(a.reshape(shape) for a in _map_in_blocks(lambda a: _root(*a, revs), lanes, _BLOCK))


# the scalars of a solution that its derivative needs
_Q = ("x", "lam", "T", "r1n", "r2n", "c", "s", "hn", "sign")


def _solve_lanes(r1, r2, tof, mu, prograde, right, revs):
    """(v1, v2, ok) and the scalars the derivative rule needs, for a flat batch (or any batch up to
    _BLOCK lanes): the geometry and the velocities on the whole of it, the roots block by block."""
    p1, p2 = _components(r1), _components(r2)
    g = _geometry(p1, p2, tof, mu, prograde)
    x, ok = _root_in_blocks(g["lam"], g["T"], g["ok"], right, revs)
    # the dummy problem where there is no solution is set here, not returned by the loop over the blocks
    # (8 MB less at 10^6)
    lam, T = _well_posed(ok, g["lam"], g["T"], revs)
    g.update(x=x, lam=lam, T=T)
    v1, v2 = _velocities(x, ok, g, p1, p2, mu)
    return (jnp.stack(v1, axis=-1), jnp.stack(v2, axis=-1), ok), {k: g[k] for k in _Q}


def _solve_in_blocks(r1, r2, tof, mu, prograde, right, revs, tangents=None):
    """(v1, v2, ok) for a batch of any shape (see `lambert_izzo`), and with tangents = (dr1, dr2, dtof, dmu)
    also their (dv1, dv2) (`_tangents_in_blocks`).

    Above _BLOCK lanes the batch is solved as _SPLIT independent parts (`_solve_lanes` each): XLA's CPU
    runtime runs independent operations side by side (few single operations are split across threads),
    so both cores stay busy, also through the loops over the blocks and their tails. Each part also
    computes its own tangents: computed on the whole batch from the parts' concatenated scalars, the
    loops that assemble dv1 and dv2 were not vectorised (a reverse-mode gradient at 10^5 lanes: 3.15 ->
    2.87 forward passes, same process)."""

    def solve(r1, r2, tof, mu, prograde, right, *tangents):
        out, q = _solve_lanes(r1, r2, tof, mu, prograde, right, revs)
        if not tangents:
            return out
        return out, _tangents_in_blocks(q, out[2], r1, r2, tof, mu, *tangents, revs)

    shape = tof.shape
    n = tof.size
    lanes = [r1, r2, tof, mu, prograde, right] + list(tangents or ())
    if n <= _BLOCK or _explicitly_sharded(tof):
        return solve(*lanes)
    per_lane = [k for k, a in enumerate(lanes) if jnp.ndim(a) > 0]  # mu, prograde, right, dmu may be scalars
    flat = [jnp.broadcast_to(a, shape + a.shape[len(shape):]).reshape((n,) + a.shape[len(shape):])
            if k in per_lane else a for k, a in enumerate(lanes)]
    # lax.split rather than slices: its transpose (in a reverse-mode gradient) is one concatenation, a
    # slice's is a zero-padded copy of the whole batch per part
    sizes = [n * (k + 1) // _SPLIT - n * k // _SPLIT for k in range(_SPLIT)]
    pieces = [lax.split(a, sizes) if k in per_lane else [a] * _SPLIT for k, a in enumerate(flat)]
    parts = [solve(*(p[i] for p in pieces)) for i in range(_SPLIT)]
    return jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs).reshape(shape + xs[0].shape[1:]), *parts)


@partial(jax.custom_jvp, nondiff_argnums=(6,))
def _lambert(r1, r2, tof, mu, prograde, right, revs):
    return _solve_in_blocks(r1, r2, tof, mu, prograde, right, revs)


@_lambert.defjvp
def _lambert_jvp(revs, primals, tangents):
    """Derivative of the solution through a handful of scalars per lane (`_tangent_components`); the vector
    geometry of the forward pass is never differentiated."""
    r1, r2, tof, mu, prograde, right = primals
    dr1, dr2, dtof, dmu, _, _ = tangents
    (v1, v2, ok), (dv1, dv2) = _solve_in_blocks(r1, r2, tof, mu, prograde, right, revs, tangents=(dr1, dr2, dtof, dmu))
    return (v1, v2, ok), (dv1, dv2, np.zeros(np.shape(ok), dtype=jax.dtypes.float0))


def _tangents_in_blocks(q, ok, r1, r2, tof, mu, dr1, dr2, dtof, dmu, revs):
    """(dv1, dv2) for the tangents dr1, dr2, dtof and dmu (`_tangent_components`), in blocks of
    _TANGENT_BLOCK lanes under jax.checkpoint above that size."""
    shape, n = ok.shape, ok.size
    comps = [_components(a) for a in (r1, r2, dr1, dr2)]
    lanes = ([q[k] for k in _Q], ok, comps, tof, mu, dtof, dmu)
    f = lambda a: _tangent_components(dict(zip(_Q, a[0])), a[1], *a[2], *a[3:], revs)
    if n <= _TANGENT_BLOCK or _explicitly_sharded(ok):
        out = f(lanes)
    else:
        flat = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, shape).reshape(n) if jnp.ndim(a) else a, lanes)
        out = [a.reshape(shape) for a in _map_in_blocks(jax.checkpoint(f), flat, _TANGENT_BLOCK)]
    return jnp.stack(out[:3], axis=-1), jnp.stack(out[3:], axis=-1)


def _tangent_components(q, ok, p1, p2, d1, d2, tof, mu, dtof, dmu, revs):
    """The components of (dv1, dv2) from those of the tangents of r1, r2, tof and mu, given the scalars q of
    the solution: the implicit function theorem gives dx from dlambda and dT (`_root_tangent`, as in
    `_x_solver`), and the velocities follow from `_velocity_coefficients`."""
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
    dx = _root_tangent(x, lam, T, dlam, dT, revs)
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


def lambert_izzo(r1, r2, tof, mu, revs: int = 0, prograde=True, right_branch=False):
    """Core solver: returns (v1, v2, ok) for arrays r1, r2 (..., 3), tof (...), broadcast together.

    revs is static; prograde and right_branch are bools, or bool arrays that broadcast against the batch
    shape (one direction and branch per lane: several options of a transfer in one call, which compiles
    the solver once instead of once per option).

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
    return _lambert(r1, r2, tof, mu, prograde, right, revs)
