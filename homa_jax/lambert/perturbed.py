"""Lambert's problem in a force model: `lambert_perturbed(r1, r2, tof, model)`, batched and differentiable.

Shooting on the departure velocity: from Izzo's two-body solution, Newton's method on the miss at r2,
with the Jacobian by forward-mode differentiation through a fixed-step RK8 flight. Point mass and zonal
models take the batch as rows (`rows_shooting`: steps in Sundman's variable, the span of that variable a
fourth unknown beside v1, Newton steps on flights in coarser steps, a backtracking line search where a
Newton step overshoots, chord steps on full flights near the root, parts on every core from Python);
other models fly each lane in time steps through `dynamics.flight.fly` under `vmap` (`shoot`, also the
optimiser's). Every lane stops when its miss is below `tol_km`; a lane that does not converge, or goes
non-finite, is flagged. Derivatives with respect to r1, r2, tof and the start time come from the implicit
function theorem at the solution (no differentiation through the iterations).

Status per lane (`homa_jax.Status`): OK, IMPACT (converged, but the arc dips below the central body's
radius: no transfer, and fixed steps through such a perigee are not accurate), NO_GUESS (no two-body solution
to start from, e.g. a tof below the minimum for `revs`), NOT_CONVERGED (the miss is still above tol_km after
max_iter steps), NON_FINITE.
v1 and v2 are NaN where the status is not OK.
"""
from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .._array import check_finite, check_last_axis, f64, is_concrete, norm
from ..compiled import compiled_call, under_trace
from ..status import STATUS_NAMES as STATUS_NAMES, Status
from ..dynamics.flight import fly
from ..dynamics.forces import ForceModel, rows_acceleration
from ..dynamics.kepler import arc_min_radius, arc_universal_anomaly, kepler
from .izzo import lambert_izzo
from .rows_shooting import MAX_STEP_KM_S, rows_shoot, shoot_from_python, two_body_jacobian

OK, IMPACT, NO_GUESS, NOT_CONVERGED, NON_FINITE = (int(s) for s in (
    Status.OK, Status.IMPACT, Status.NO_GUESS, Status.NOT_CONVERGED, Status.NON_FINITE))


def _arrival(model, steps, r1, v1, t0, tof):
    y, _ = fly(model, jnp.concatenate([r1, v1]), t0, tof, steps, lowest=False)
    return y


def _newton(model, steps, tol_km, max_iter, r1, r2, t0, tof, v1):
    """Newton on v1 (3,) for one lane; returns (v1, v2, miss in km) at the last iterate flown."""
    def miss_and_jacobian(v):
        def f(v_):
            y = _arrival(model, steps, r1, v_, t0, tof)
            return y[:3] - r2, (y[:3] - r2, y)
        jac, (res, y) = jax.jacfwd(f, has_aux=True)(v)
        return res, jac, y

    def cond(c):
        _, _, _, miss, it = c
        return (it == 0) | ((miss > tol_km) & (it <= max_iter) & jnp.isfinite(miss))

    def body(c):  # fly the current iterate, then step from it unless it has converged
        v, _, _, _, it = c
        res, jac, y = miss_and_jacobian(v)
        miss = norm(res)
        dv = -jnp.linalg.solve(jac, res)
        dv = dv * jnp.minimum(1.0, MAX_STEP_KM_S / jnp.maximum(norm(dv), 1e-300))
        return jnp.where(miss > tol_km, v + dv, v), v, y, miss, it + 1

    _, v, y, miss, _ = lax.while_loop(cond, body, (v1, v1, jnp.zeros(6), jnp.inf, 0))
    return v, y[3:], miss


@partial(jax.custom_jvp, nondiff_argnums=(1, 2, 3))
def shoot(model, steps, tol_km, max_iter, r1, r2, t0, tof, v1_guess):
    """Shooting for one lane. The model's tables are arrays (traced under jit) that derivatives ignore."""
    return _newton(model, steps, tol_km, max_iter, r1, r2, t0, tof, v1_guess)


@shoot.defjvp
def _shoot_jvp(steps, tol_km, max_iter, primals, tangents):
    """At the solution r(v1; r1, t0, tof) = r2: J dv1 = dr2 - (dr/dr1 dr1 + dr/dt0 dt0 + dr/dtof dtof)."""
    model, r1, r2, t0, tof, v1_guess = primals
    _, dr1, dr2, dt0, dtof, _ = tangents
    v1, v2, miss = shoot(model, steps, tol_km, max_iter, r1, r2, t0, tof, v1_guess)
    v1 = lax.stop_gradient(v1)
    arrive = partial(_arrival, model, steps)
    jac = jax.jacfwd(arrive, argnums=1)(r1, v1, t0, tof)[:3]
    _, dy_a = jax.jvp(arrive, (r1, v1, t0, tof), (dr1, jnp.zeros_like(v1), dt0, dtof))
    dv1 = jnp.linalg.solve(jac, dr2 - dy_a[:3])
    _, dy_b = jax.jvp(lambda v: arrive(r1, v, t0, tof), (v1,), (dv1,))
    return (v1, v2, miss), (dv1, dy_a[3:] + dy_b[3:], jnp.zeros_like(miss))


def steps_for(tof_max_s: float, step_s: float) -> int:
    """RK8 steps for arcs of up to tof_max_s with steps of at most step_s, rounded up to a power of 2
    (so that nearby batches share their compiled program)."""
    return 1 << max(0, math.ceil(math.log2(max(1.0, tof_max_s / step_s))))


def _two_body_starts(r1, r2, tof, mu, revs, prograde, right):
    """(v1 of the two-body solution to start from, whether there is one) for broadcast (..., 3) arrays;
    lanes without one get a harmless circular-speed start (they are flagged NO_GUESS afterwards)."""
    lead = tof.shape
    g1, _, has_guess = lambert_izzo(r1, r2, tof, mu, revs, jnp.broadcast_to(prograde, lead),
                                    jnp.broadcast_to(right, lead))
    fallback = jnp.sqrt(mu / norm(r1, keepdims=True)) * jnp.cross(jnp.array([0.0, 0.0, 1.0]), r1) / norm(r1, keepdims=True)
    return jnp.where(has_guess[..., None], g1, fallback), has_guess


def _lowest_radius(r1, v1, tof, mu):
    """The lowest radius (km) of the two-body arc from (r1, v1) over tof: where a solution dips into the
    central body, fixed steps are not accurate and the arc is no transfer."""
    state = jnp.concatenate([f64(r1), f64(v1)], -1)
    return arc_min_radius(state, f64(tof), mu, kepler(state, f64(tof), mu))


def _with_status(xp, has_guess, v1, v2, miss, tol_km, lowest, radius):
    """(v1, v2, status): NaN velocities where the status (NumPy or JAX arrays, `xp`) is not OK."""
    finite = xp.isfinite(miss) & xp.all(xp.isfinite(v1), -1) & xp.all(xp.isfinite(v2), -1)
    status = xp.where(miss <= tol_km, xp.where(lowest < radius, IMPACT, OK), NOT_CONVERGED)
    status = xp.where(~has_guess, NO_GUESS, xp.where(~finite, NON_FINITE, status))
    good = (status == OK)[..., None]
    return xp.where(good, v1, np.nan), xp.where(good, v2, np.nan), status.astype(np.int32)


def solve_lambert_perturbed(r1, r2, tof, model: ForceModel, t0, steps: int, *, revs: int = 0, prograde=True,
                            right=False, tol_km: float = 1e-6, max_iter: int = 12):
    """The jit-ready core of `lambert_perturbed` for (..., 3) arrays: (v1, v2, status, miss_km).
    prograde and right may be arrays (per lane); steps is the static number of RK8 steps of every lane."""
    r1, r2, tof, t0 = f64(r1), f64(r2), f64(tof), f64(t0)
    lead = jnp.broadcast_shapes(r1.shape[:-1], r2.shape[:-1], jnp.shape(tof), jnp.shape(t0))
    r1, r2 = jnp.broadcast_to(r1, lead + (3,)), jnp.broadcast_to(r2, lead + (3,))
    tof, t0 = jnp.broadcast_to(tof, lead), jnp.broadcast_to(t0, lead)
    g1, has_guess = _two_body_starts(r1, r2, tof, model.central.mu, revs, prograde, right)
    flat = lambda a, k: a.reshape((-1,) + a.shape[len(lead):]) if k else a.reshape(-1)
    acceleration = rows_acceleration(model)
    if acceleration is not None:  # the whole batch as rows in one loop
        v1, v2, miss, _ = rows_shoot(acceleration, model.central.mu, int(steps), float(tol_km), int(max_iter) + 1,
                                     flat(r1, 1).T, flat(r2, 1).T, flat(tof, 0), flat(g1, 1).T)
        v1, v2 = v1.T, v2.T
    else:
        solve = partial(shoot, model, int(steps), float(tol_km), int(max_iter))
        v1, v2, miss = jax.vmap(solve)(flat(r1, 1), flat(r2, 1), flat(t0, 0), flat(tof, 0), flat(g1, 1))
    v1, v2, miss = v1.reshape(lead + (3,)), v2.reshape(lead + (3,)), miss.reshape(lead)
    lowest = _lowest_radius(r1, jnp.where(jnp.isfinite(v1), v1, g1), tof, model.central.mu)
    return (*_with_status(jnp, has_guess, v1, v2, miss, tol_km, lowest, model.central.radius), miss)


def _solve_rows_from_python(r1, r2, tof, t0, model, steps, step_s, revs, prograde, right, tol_km, max_iter):
    """`lambert_perturbed` for concrete inputs and a model with `rows_acceleration`: the starts compiled
    once per padded size, then the Newton rounds in parts on the cores; steps (every lane) or, if None,
    for each lane the fewest steps whose time step at the lowest point of its two-body arc is at most step_s."""
    lead = np.broadcast_shapes(np.shape(r1)[:-1], np.shape(r2)[:-1], np.shape(tof), np.shape(t0))  # t0: no effect
    r1, r2 = (np.broadcast_to(np.asarray(a, float), lead + (3,)).reshape(-1, 3) for a in (r1, r2))
    tof = np.broadcast_to(np.asarray(tof, float), lead).reshape(-1)
    mu = model.central.mu
    g1, has_guess, span, dt_low, jac = (np.asarray(a) for a in compiled_call(
        _flat_starts, r1, r2, tof, core_ndims=(1, 1, 0), mu=mu, revs=revs, prograde=prograde, right=right))
    per_lane = np.broadcast_to(steps, tof.shape) if steps else np.maximum(1, np.ceil(dt_low / step_s - 1e-9))
    v1, v2, miss = shoot_from_python(rows_acceleration(model), mu, per_lane, tol_km, max_iter + 1, r1, r2, tof, g1,
                                     span, jac, has_guess)
    lowest = np.asarray(compiled_call(_lowest_radius, r1, np.where(np.isfinite(v1), v1, g1), tof,
                                      core_ndims=(1, 1, 0), mu=mu))
    v1, v2, status = _with_status(np, has_guess, v1, v2, miss, tol_km, lowest, model.central.radius)
    return jnp.asarray(v1.reshape(lead + (3,))), jnp.asarray(v2.reshape(lead + (3,))), jnp.asarray(status.reshape(lead))


def _flat_starts(r1, r2, tof, mu, revs, prograde, right):
    """The two-body starts, their spans of Sundman's variable, the time a step of that span takes at the
    lowest point of the arc (s: the steps of at most step_s there are this over step_s), and the two-body
    Jacobian of the shooting there."""
    r1, r2, tof = f64(r1), f64(r2), f64(tof)
    g1, has_guess = _two_body_starts(r1, r2, tof, mu, revs, prograde, right)
    span = arc_universal_anomaly(jnp.concatenate([r1, g1], -1), tof, mu)
    return (g1, has_guess, span, span * _lowest_radius(r1, g1, tof, mu) / np.sqrt(mu),
            two_body_jacobian(mu, r1.T, g1.T, span))


@partial(jax.jit, static_argnames=("steps", "revs", "prograde", "right", "tol_km", "max_iter"))
def _solve_jit(r1, r2, tof, t0, model, steps, revs, prograde, right, tol_km, max_iter):
    v1, v2, status, _ = solve_lambert_perturbed(r1, r2, tof, model, t0, steps, revs=revs, prograde=prograde,
                                                right=right, tol_km=tol_km, max_iter=max_iter)
    return v1, v2, status


def lambert_perturbed(r1, r2, tof, model: ForceModel, *, t0_s=0.0, revs: int = 0, prograde: bool = True,
                      branch: str = "left", step_s: float = 120.0, steps: int | None = None, tol_km: float = 1e-6,
                      max_iter: int = 12):
    """The velocities at r1 and r2 of the flight in `model` that joins them in tof: Lambert's problem in a
    force model, by shooting from the two-body solution.

    Args:
        r1: departure positions (..., 3) (km), at t0_s; leading shapes broadcast with r2, tof and t0_s.
        r2: arrival positions (..., 3) (km), tof seconds later.
        tof: times of flight (...) (s), positive.
        model: the `ForceModel` flown (its epoch is t = 0).
        t0_s: departure times (...) (s from the model's epoch).
        revs, prograde, branch: the two-body solution shooting starts from, as in `hj.lambert`.
        step_s: the longest RK8 step (s) when `steps` is not given: in a point mass or zonal model, where
            steps are equal in Sundman's variable, the time step at the lowest point of the two-body arc.
        steps: RK8 steps of every lane. Default: in a point mass or zonal model, the fewest that keep each
            lane's time step at the lowest point of its two-body arc within step_s; in other models enough
            for step_s on the longest tof, rounded up to a power of 2. Give it under your own jit, where
            tof is not known.
        tol_km: a lane converges when it misses r2 by at most this (km).
        max_iter: steps on v1 at most (Newton, chord and line-search steps alike).

    Returns:
        v1, v2 (..., 3) (km/s), NaN where status is not OK, and status (...): a `Status` per lane (the
        module docstring lists them). Differentiable (jvp and grad) with respect to r1, r2, tof and t0_s.

    Raises:
        ValueError: not a ForceModel, a bad branch or revs, a last axis other than 3, non-positive tol_km,
            step_s or max_iter; from Python also non-finite inputs, tof <= 0 or a zero position."""
    if not isinstance(model, ForceModel):
        raise ValueError(f"model must be a homa_jax.ForceModel, got {type(model).__name__}")
    if branch not in ("left", "right"):
        raise ValueError(f"branch must be 'left' or 'right', got {branch!r}")
    if isinstance(revs, bool) or not isinstance(revs, (int, np.integer)) or revs < 0:
        raise ValueError(f"revs must be a non-negative integer, got {revs!r}")
    check_last_axis("r1", r1, 3)
    check_last_axis("r2", r2, 3)
    if not (tol_km > 0 and step_s > 0 and max_iter >= 1):
        raise ValueError(f"tol_km, step_s and max_iter must be positive, got {tol_km}, {step_s}, {max_iter}")
    given_steps = steps
    if is_concrete(r1, r2, tof, t0_s):
        for name, value in (("r1", r1), ("r2", r2), ("tof", tof), ("t0_s", t0_s)):
            check_finite(name, value)
        tof_np = np.asarray(tof, float)
        if np.any(tof_np <= 0):
            raise ValueError(f"tof must be positive, got {tof_np[tof_np <= 0]} s")
        for name, r in (("r1", r1), ("r2", r2)):
            if np.any(np.linalg.norm(np.asarray(r, float), axis=-1) == 0):
                raise ValueError(f"{name} must be non-zero position vectors")
        if steps is None:
            steps = steps_for(float(tof_np.max()), step_s)
    elif steps is None:
        raise ValueError("steps must be given when tof is traced (under jit, grad or vmap)")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if rows_acceleration(model) is not None and not under_trace(r1, r2, tof, t0_s):
        return _solve_rows_from_python(r1, r2, tof, t0_s, model, None if given_steps is None else int(steps),
                                       float(step_s), int(revs), bool(prograde), branch == "right", float(tol_km),
                                       int(max_iter))
    return _solve_jit(r1, r2, tof, t0_s, model, int(steps), int(revs), bool(prograde), branch == "right",
                      float(tol_km), int(max_iter))
