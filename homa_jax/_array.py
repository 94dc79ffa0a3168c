"""Small array helpers shared by the core: float64 promotion, safe norms, edge checks."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def f64(x):
    """`x` as a float64 JAX array (float32 inputs are promoted: the core computes in float64)."""
    return jnp.asarray(x, dtype=jnp.float64)


def norm(v, axis=-1, keepdims=False):
    """Euclidean norm whose gradient is zero, not NaN, at the zero vector."""
    sq = jnp.sum(v * v, axis=axis, keepdims=keepdims)
    safe = jnp.where(sq > 0.0, sq, 1.0)
    return jnp.where(sq > 0.0, jnp.sqrt(safe), 0.0)


def is_concrete(*xs) -> bool:
    """True when none of `xs` is a tracer, so that edge checks may look at values."""
    return not any(isinstance(x, jax.core.Tracer) for x in xs)


def check_last_axis(name: str, x, n: int):
    """Raise a clear error unless `x` has a trailing axis of length `n` (edge check, not jitted)."""
    shape = np.shape(x)
    if len(shape) == 0 or shape[-1] != n:
        raise ValueError(f"{name} must have shape (..., {n}), got shape {shape}")


def check_mu(mu):
    """Raise a clear error unless a concrete gravitational parameter is positive and finite (edge check)."""
    if is_concrete(mu):
        m = np.asarray(mu, float)
        if not (np.all(np.isfinite(m)) and np.all(m > 0)):
            raise ValueError(f"mu must be positive and finite (km^3/s^2), got {mu}")


def check_finite(name: str, x):
    """Raise a clear error if a concrete `x` holds NaN or inf (tracers pass: checks are for edges)."""
    if is_concrete(x) and not np.all(np.isfinite(np.asarray(x))):
        raise ValueError(f"{name} contains NaN or inf: {np.asarray(x)!r}")


def implicit_root(residual, solve):
    """A scalar root `x(p)` of `residual(x, *p) = 0` whose derivatives come from the implicit function theorem.

    `solve(*p)` finds the root numerically (any iteration: it is never differentiated);
    dx = -(dF/dp . dp) / (dF/dx). Works elementwise on arrays of any shape, forward and reverse mode.
    `solve` must return a finite x in every lane: the derivative rule is evaluated everywhere, and a NaN
    there would poison gradients even where it is masked out afterwards.
    """

    @jax.custom_jvp
    def root(*params):
        return solve(*params)

    @root.defjvp
    def root_jvp(primals, tangents):
        x = root(*primals)
        _, dres_dp = jax.jvp(lambda *p: residual(x, *p), primals, tangents)
        _, dres_dx = jax.jvp(lambda x_: residual(x_, *primals), (x,), (jnp.ones_like(x),))
        return x, -dres_dp / dres_dx

    return root
