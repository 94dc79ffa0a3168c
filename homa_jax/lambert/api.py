"""Public Lambert functions: `lambert` (jit-friendly, NaN on failure), `lambert_with_status`,
`lambert_all` (every solution up to a number of revolutions, with a mask) and `solve_lambert` (an edge
wrapper that raises clear errors).

Conventions: r1, r2 (..., 3) in km, tof (...) in s, mu in km^3/s^2, results in km/s; leading shapes
broadcast. `prograde=True` means motion counter-clockwise about +z (angular momentum with h_z >= 0).
For revs >= 1 there are two solutions, Izzo's two branches: `branch="left"` has the smaller x and the
smaller semi-major axis (Der's "high" path), `branch="right"` the larger x and semi-major axis (Der's
"low" path); pykep orders its multi-revolution solutions the same way.
Degenerate geometry: at a transfer angle of exactly 0 or 180 degrees the transfer plane is undefined and
the result is NaN (not ok); near those angles the solution is well defined but ill-conditioned.
Float32 inputs are promoted to float64 (the whole core computes in float64).
"""
from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jaxtyping import ArrayLike, Bool, Float

from .._array import check_finite, check_last_axis, check_mu, f64, is_concrete
from ..compiled import compiled_call
from ..status import lanes_text, strict_check
from .izzo import lambert_izzo

_BRANCHES = ("left", "right")
# XLA combines a call's temporary memory into one block (80 MB at 10^6 lanes), which glibc maps afresh at
# every call and the kernel faults in page by page; blocks of at most 4 MiB are served from memory malloc
# already holds (BENCHMARKS.md, Lambert). 4 MiB holds a half batch of 2^20 lanes: a smaller limit leaves
# those arrays outside the blocks, with a warning from XLA for each.
COMPILER_OPTIONS = {"xla_multiheap_size_constraint_per_heap": 4 << 20}  # of calls from Python, on the CPU


def _call(fn, *arrays, core_ndims=None, **static):
    """fn(*arrays, **static) as one compiled program from Python (split heaps on the CPU), inline under a trace."""
    return compiled_call(fn, *arrays, core_ndims=core_ndims,
                         compiler_options=COMPILER_OPTIONS if jax.default_backend() == "cpu" else None, **static)


def _check_static(revs, branch):
    if isinstance(revs, bool) or not isinstance(revs, (int, np.integer)) or revs < 0:
        raise ValueError(f"revs must be a non-negative integer (static), got {revs!r}")
    if branch not in _BRANCHES:
        raise ValueError(f"branch must be 'left' or 'right', got {branch!r}")


def lambert_with_status(r1: Float[ArrayLike, "*batch 3"], r2: Float[ArrayLike, "*batch 3"],
                        tof: Float[ArrayLike, "*batch"], mu: float, revs: int = 0, prograde: bool = True,
                        branch: str = "left") -> tuple[Float[Array, "*batch 3"], Float[Array, "*batch 3"],
                                                       Bool[Array, "*batch"]]:
    """Velocities at r1 and r2 of the conic from r1 to r2 in `tof` with `revs` revolutions, and whether it exists.

    Args:
        r1: departure positions (km); leading shapes broadcast with r2 and tof.
        r2: arrival positions (km).
        tof: times of flight (s).
        mu: gravitational parameter (km^3/s^2), positive.
        revs: whole revolutions (static), 0 or more.
        prograde: motion counter-clockwise about +z.
        branch: "left" or "right" (Izzo's branches, for revs >= 1).

    Returns:
        v1: velocities at r1 (km/s), NaN where ok is False.
        v2: velocities at r2 (km/s), NaN where ok is False.
        ok: False where there is no solution: tof <= 0, r1 or r2 zero or non-finite, a transfer angle of
            exactly 0 or 180 degrees, too short a tof for `revs` revolutions.

    Raises:
        ValueError: a last axis other than 3, mu not positive, revs or branch not allowed (before tracing).
    """
    _check_static(revs, branch)
    check_last_axis("r1", r1, 3)
    check_last_axis("r2", r2, 3)
    check_mu(mu)
    # the number of revolutions, the direction and the branch are arguments, not static: every multi-revolution
    # option shares one program (per padded batch size), and the zero-revolution ones another
    return _call(_solve, r1, r2, tof, mu, np.float64(revs), np.asarray(bool(prograde)), np.asarray(branch == "right"),
                 core_ndims=(1, 1, 0, 0, 0, 0, 0), multi=bool(revs > 0))


def _solve(r1, r2, tof, mu, revs, prograde, right, multi):
    return lambert_izzo(f64(r1), f64(r2), f64(tof), f64(mu), revs if multi else 0, prograde, right)


def lambert(r1: Float[ArrayLike, "*batch 3"], r2: Float[ArrayLike, "*batch 3"], tof: Float[ArrayLike, "*batch"],
            mu: float, revs: int = 0, prograde: bool = True, branch: str = "left", *,
            strict: bool = False) -> tuple[Float[Array, "*batch 3"], Float[Array, "*batch 3"]]:
    """Velocities (v1, v2) in km/s at r1 and r2 of the transfer from r1 to r2 in tof; NaN where there is none.

    Args:
        r1: departure positions (km), as in `lambert_with_status`.
        r2: arrival positions (km).
        tof: times of flight (s).
        mu: gravitational parameter (km^3/s^2).
        revs: whole revolutions (static).
        prograde: motion counter-clockwise about +z.
        branch: "left" or "right".
        strict: make a missing solution an error instead of NaN.

    Returns:
        v1: velocities at r1 (km/s), NaN where there is no solution (called from Python, a RuntimeWarning
            says how many; `lambert_with_status` gives the flag, `solve_lambert` raises saying why).
        v2: velocities at r2 (km/s), NaN likewise.

    Raises:
        ValueError: as `lambert_with_status`; with strict=True also where a lane has no solution, naming the
            lanes (from Python). Under jit, strict=True is a `jax.experimental.checkify` check: wrap the
            function in `checkify.checkify` to receive it.
    """
    v1, v2, ok = lambert_with_status(r1, r2, tof, mu, revs, prograde, branch)
    if strict:
        strict_check(~ok, lambda bad: f"{bad.sum()} of {bad.size} Lambert problems have no solution "
                                      f"({lanes_text(bad)}): tof <= 0, a zero or non-finite position, a transfer "
                                      "angle of 0 or 180 deg, or too short a tof for the revolutions")
    elif is_concrete(ok):
        bad = int(np.size(ok) - np.count_nonzero(np.asarray(ok)))
        if bad:
            warnings.warn(f"{bad} of {np.size(ok)} Lambert problems have no solution (NaN): tof <= 0, a zero or "
                          "non-finite position, a transfer angle of 0 or 180 deg, or too short a tof for the "
                          "revolutions; lambert_with_status flags each, solve_lambert says why",
                          RuntimeWarning, stacklevel=2)
    return v1, v2


def lambert_all(r1, r2, tof, mu, max_revs: int = 0, prograde: bool = True):
    """Every solution with 0..max_revs revolutions, both branches, in one call.

    Args:
        r1, r2: departure and arrival positions (..., 3) (km); leading shapes broadcast with tof.
        tof: times of flight (...) (s).
        mu: gravitational parameter (km^3/s^2), positive.
        max_revs: the most whole revolutions (static), 0 or more.
        prograde: motion counter-clockwise about +z.

    Returns:
        v1, v2 (..., K, 3) and ok (..., K) per option, as in `lambert_with_status`, with revs (K,) and
        right (K,) naming the options: K = 1 + 2 max_revs, ordered [0 rev, 1 left, 1 right, 2 left, ...].

    Raises:
        ValueError: a last axis other than 3, mu not positive, max_revs not a non-negative integer (before
            tracing)."""
    _check_static(max_revs, "left")
    check_last_axis("r1", r1, 3)
    check_last_axis("r2", r2, 3)
    check_mu(mu)
    # the direction is an argument, not static: both directions share the program
    v1, v2, ok = _call(_solve_all, r1, r2, tof, mu, np.asarray(bool(prograde)), core_ndims=(1, 1, 0, 0, 0),
                       max_revs=int(max_revs))
    revs, right = _multi_options(max_revs)
    return v1, v2, ok, np.concatenate([[0], revs]), np.concatenate([[False], right])


def _multi_options(max_revs: int):
    """(revs, right) of the multi-revolution options, in `lambert_all`'s order: 1 left, 1 right, 2 left, ..."""
    return np.repeat(np.arange(1, max_revs + 1), 2), np.tile([False, True], max_revs)


def _solve_all(r1, r2, tof, mu, prograde, max_revs):
    """The zero-revolution solution, then every multi-revolution option in one call of the multi-revolution
    solver, with the options as a trailing batch axis: two compiled solvers for any max_revs."""
    r1, r2, tof = f64(r1), f64(r2), f64(tof)
    v1, v2, ok = _solve(r1, r2, tof, mu, 0, prograde, False, False)
    v1, v2, ok = v1[..., None, :], v2[..., None, :], ok[..., None]
    if max_revs:
        revs, right = _multi_options(max_revs)
        lead = jnp.broadcast_shapes(r1.shape[:-1], r2.shape[:-1], tof.shape) + revs.shape
        per_option = lambda r: jnp.broadcast_to(r[..., None, :], lead + (3,))
        m1, m2, m_ok = _solve(per_option(r1), per_option(r2), jnp.broadcast_to(tof[..., None], lead), mu,
                              revs.astype(float), prograde, right, True)
        v1, v2, ok = jnp.concatenate([v1, m1], -2), jnp.concatenate([v2, m2], -2), jnp.concatenate([ok, m_ok], -1)
    return v1, v2, ok


def solve_lambert(r1, r2, tof, mu, revs: int = 0, prograde: bool = True, branch: str = "left"):
    """Edge wrapper of `lambert` for concrete inputs: the same result, or an error that says why not.

    Args:
        r1, r2, tof, mu, revs, prograde, branch: as in `lambert_with_status`.

    Returns:
        v1, v2 (..., 3) (km/s).

    Raises:
        ValueError: a bad argument (as in `lambert_with_status`, or non-finite values, tof <= 0, a zero
            position), or a problem without a solution: a transfer angle of 0 or 180 degrees, a tof below
            the minimum for `revs` revolutions, or no convergence."""
    _check_static(revs, branch)
    check_last_axis("r1", r1, 3)
    check_last_axis("r2", r2, 3)
    for name, value in (("r1", r1), ("r2", r2), ("tof", tof), ("mu", mu)):
        check_finite(name, value)
    r1a, r2a, tofa = np.asarray(r1, float), np.asarray(r2, float), np.asarray(tof, float)
    check_mu(mu)
    if np.any(tofa <= 0):
        raise ValueError(f"tof must be positive, got {tofa[tofa <= 0]} s")
    if np.any(np.linalg.norm(r1a, axis=-1) == 0) or np.any(np.linalg.norm(r2a, axis=-1) == 0):
        raise ValueError("r1 and r2 must be non-zero position vectors")
    v1, v2, ok = lambert_with_status(r1a, r2a, tofa, mu, revs, prograde, branch)
    if is_concrete(ok) and not np.all(np.asarray(ok)):
        r1b, r2b = np.broadcast_arrays(r1a, r2a)
        cross = np.linalg.norm(np.cross(r1b, r2b), axis=-1) / (np.linalg.norm(r1b, axis=-1) * np.linalg.norm(r2b, axis=-1))
        if np.any(np.broadcast_to(cross <= 1e-12, np.shape(ok)) & ~np.asarray(ok)):
            raise ValueError("transfer angle of 0 or 180 degrees: the transfer plane is undefined")
        if revs > 0:
            raise ValueError(f"no {revs}-revolution solution: the time of flight is shorter than the minimum "
                             f"for {revs} revolution(s)")
        raise ValueError("the Lambert solver did not converge for this geometry")
    return v1, v2
