"""Elementary functions for the Lambert solver, cheaper than the library's on the CPU: Horner and Estrin
polynomials, frexp-style splitting, and arccos / arccosh as one polynomial (`acos_acosh`)."""
from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
from jax import lax

# S(w) = sum_k w^k / (2k + 1), so that atan(t) = t S(-t^2) and atanh(t) = t S(t^2), as a polynomial of
# degree 11 on -tan(pi/8)^2 <= w <= ((sqrt 2 - 1)/(sqrt 2 + 1))^2, the range the reductions in `acos_acosh` leave;
# least-squares fit at 200 Chebyshev nodes in 40-digit arithmetic (mpmath), within 2e-17 of S there
_S_POLY = (1.0, 0.33333333333333337, 0.19999999999986268, 0.14285714285489604, 0.1111111113905867,
           0.09090909951688965, 0.07692302173913729, 0.06666053016201537, 0.05870329711993791,
           0.05143322067301683, 0.04075271342320986, 0.020877815447283225)
_TAN_PI_8, _TAN_3PI_8 = np.sqrt(2.0) - 1.0, np.sqrt(2.0) + 1.0


def horner(coefficients, z):
    """sum_k coefficients[k] z^k as two Horner chains evaluated side by side, the low half plus z^h times
    the high half: each Horner step waits for the one before, and the CPU overlaps two independent
    chains, so this halves the wait. For |z| < 1 it is as accurate as one chain: the high half's
    rounding is scaled by |z|^h."""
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


def log2_guess(z):
    """log2(z) for z > 0, within 1e-9: enough for an initial guess, at a third of the cost of jnp.log
    (log m = 2 atanh(t), t = (m - 1)/(m + 1), |t| <= 0.172, five terms of the series)."""
    m, e = _mantissa_exponent(z)
    t = (m - 1.0) / (m + 1.0)
    return e + (2.0 / np.log(2.0)) * t * horner((1.0, 1 / 3, 1 / 5, 1 / 7, 1 / 9), t * t)


def exp2_guess(u):
    """2^u within 2e-10 relative (|u| <= 1000): 2^n times the Taylor series of 2^f, f = u - n in [-1/2, 1/2]."""
    n = jnp.round(jnp.clip(u, -1000.0, 1000.0))
    f = (u - n) * np.log(2.0)
    scale = lax.bitcast_convert_type((n.astype(jnp.int64) + 1023) << 52, u.dtype)
    return scale * horner(tuple(1.0 / math.factorial(k) for k in range(9)), f)


def acos_acosh(z, w, ell):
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
    series = horner(_S_POLY, jnp.where(ell, -t2, t2))
    offset = jnp.where(ell, jnp.where(small, 0.0, jnp.where(large, np.pi / 2, np.pi / 4)),
                       jnp.where(hyp_small, 0.0, 0.5 * np.log(2.0) * e))
    return 2.0 * (offset + t * series)
