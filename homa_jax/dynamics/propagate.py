"""Numerical propagation with diffrax: `propagate(state0, ts, model, solver=...)`.

States at t = 0 (the model's epoch) are integrated to the requested output times. A batch of initial
states (..., 6) is solved lane by lane under `jax.vmap`, each lane with its own step control.
`propagate_with_events` adds an impact (or altitude) event and a status per lane.
"""
from __future__ import annotations

import warnings

from functools import partial
from typing import NamedTuple

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jaxtyping import ArrayLike, Float

from .._array import check_finite, check_last_axis, f64, is_concrete
from ..status import STATUS_NAMES as STATUS_NAMES, Status
from .forces import ForceModel
from .solvers import get_solver

DEFAULT_MODEL = ForceModel()


def _lane_params(model, params, lead_shape):
    """The traced parameters flattened to one value per lane, (L,) with L = prod(lead_shape), for vmap."""
    return {k: v.reshape(-1) for k, v in model.params_per_lane(params, lead_shape).items()}


# how derivatives pass through diffrax: reverse mode by recursive checkpointing (jax.grad, jacrev), or
# forward mode (jax.jvp, jacfwd: cheaper for few inputs, such as a state transition matrix)
ADJOINTS = {"reverse": diffrax.RecursiveCheckpointAdjoint(), "forward": diffrax.ForwardMode()}


@partial(jax.jit, static_argnames=("solver_name", "max_steps", "step_s", "throw", "adjoint"))
def _propagate(state0, t0, ts, params, model, solver_name, rtol, atol, max_steps, step_s, throw, adjoint):
    solver = get_solver(solver_name)
    term = diffrax.ODETerm(model.vector_field)
    t1 = ts[-1]
    if step_s is None:
        controller = diffrax.PIDController(rtol=rtol, atol=atol)
        dt0 = None
    else:
        controller = diffrax.ConstantStepSize()
        dt0 = jnp.sign(t1 - t0) * step_s

    def one(y0, args):
        sol = diffrax.diffeqsolve(term, solver, t0=t0, t1=t1, dt0=dt0, y0=y0, args=args,
                                  saveat=diffrax.SaveAt(ts=ts), stepsize_controller=controller,
                                  max_steps=max_steps, throw=throw, adjoint=ADJOINTS[adjoint])
        return sol.ys

    flat = state0.reshape(-1, 6)
    ys = jax.vmap(one)(flat, _lane_params(model, params, state0.shape[:-1]))
    return ys.reshape(state0.shape[:-1] + ts.shape + (6,))


def propagate(state0: Float[ArrayLike, "*batch 6"], ts: Float[ArrayLike, " T"], model: ForceModel | None = None, *,
              solver: str = "dopri8", rtol: float = 1e-12, atol: float = 1e-12, max_steps: int = 1_000_000,
              step_s: float | None = None, throw: bool = True, params: dict | None = None, t0_s: float = 0.0,
              derivatives: str = "reverse") -> Float[Array, "*batch T 6"]:
    """States at the times `ts` from states at t0_s, integrated in a force model by diffrax.

    Args:
        state0: GCRF states [r, v] (km, km/s) at t0_s; each lane has its own step control (vmap).
        ts: output times (s from the model's epoch), monotonic and on one side of t0_s (backward: ts <= t0_s,
            decreasing).
        model: a `ForceModel` (default: two-body about the Earth).
        solver: a name from `solver_names()` (diffrax or MATLAB names).
        rtol: relative tolerance of the adaptive steps (an argument of the compiled program, not part of its
            key: a new tolerance does not compile again).
        atol: absolute tolerance (km, km/s), likewise.
        max_steps: steps allowed per lane.
        step_s: a fixed step (s) instead of adaptive ones.
        throw: raise if a lane fails (max_steps, a NaN); False fills that lane with inf instead, the right
            choice for large batches where one bad lane must not stop the others.
        params: traced surface parameters, {"cd_area_over_mass_m2_kg": B, "cr_area_over_mass_m2_kg": C}, each
            a scalar or one value per state; they replace the model's values and can be differentiated.
        t0_s: time of state0 (s from the epoch).
        derivatives: "reverse" (default) supports `jax.grad` and `jax.jacrev`; "forward" supports `jax.jvp`
            and `jax.jacfwd` instead (a 6x6 state transition matrix in one pass of 6 tangents). Each mode
            refuses the other's transformations.

    Returns:
        The states at ts (km, km/s). Called from Python, a RuntimeWarning says when a trajectory passes
        below the central body's surface (`propagate_with_events` stops there).

    Raises:
        ValueError: a state0 without a last axis of 6 or not finite, ts not monotonic or on both sides of
            t0_s, a non-positive step or tolerance, an unknown solver or derivatives mode.
        TypeError: model is not a `ForceModel`.
    """
    model = DEFAULT_MODEL if model is None else model
    if not isinstance(model, ForceModel):
        raise TypeError(f"model must be a ForceModel, got {type(model).__name__}")
    get_solver(solver)  # clear error on an unknown name, before tracing
    check_last_axis("state0", state0, 6)
    check_finite("state0", state0)
    ts = f64(jnp.atleast_1d(f64(ts)))
    if ts.ndim != 1:
        raise ValueError(f"ts must be one-dimensional, got shape {ts.shape}")
    if is_concrete(ts):
        t = np.asarray(ts)
        d = np.diff(t)
        forward, backward = np.all(d >= 0) and t[0] >= t0_s, np.all(d <= 0) and t[0] <= t0_s
        if not np.all(np.isfinite(t)) or not (forward or backward):
            raise ValueError(f"ts must be finite, monotonic and on one side of t0_s = {t0_s}")
        if t[-1] == t0_s:
            raise ValueError(f"ts must reach away from t0_s = {t0_s}")
    if step_s is not None and not step_s > 0:
        raise ValueError(f"step_s must be positive, got {step_s}")
    if not (rtol > 0 and atol > 0):
        raise ValueError(f"rtol and atol must be positive, got rtol={rtol}, atol={atol}")
    if derivatives not in ADJOINTS:
        raise ValueError(f"derivatives must be one of {tuple(ADJOINTS)}, got {derivatives!r}")
    out = _propagate(f64(state0), f64(t0_s), ts, model.check_params(params), model, solver.strip().lower(),
                     float(rtol), float(atol), int(max_steps), None if step_s is None else float(step_s), bool(throw),
                     derivatives)
    if is_concrete(out):
        radii = np.linalg.norm(np.asarray(out)[..., :3], axis=-1)
        low = radii < model.central.radius
        if np.any(low):
            first = np.asarray(ts)[np.argmax(np.any(low.reshape(-1, low.shape[-1]), axis=0))]
            warnings.warn(f"the trajectory passes below the {model.central.name}'s surface (radius "
                          f"{model.central.radius:.1f} km) by t = {first:.1f} s, and is integrated on through it; "
                          "propagate_with_events stops at the impact", RuntimeWarning, stacklevel=2)
    return out


class PropagationResult(NamedTuple):
    states: jax.Array     # (..., len(ts), 6); after an event the lane holds its state at the event
    status: jax.Array     # (...,) Status: OK, IMPACT (radius below the threshold), MAX_STEPS or FAILED
    event_t_s: jax.Array  # (...,) time of the event, inf where none


OK, IMPACT, MAX_STEPS, FAILED = (int(s) for s in (Status.OK, Status.IMPACT, Status.MAX_STEPS, Status.FAILED))


@partial(jax.jit, static_argnames=("solver_name", "max_steps", "min_radius_km"))
def _propagate_events(state0, ts, params, model, solver_name, rtol, atol, max_steps, min_radius_km):
    import optimistix as optx

    solver = get_solver(solver_name)
    term = diffrax.ODETerm(model.vector_field)
    event = diffrax.Event(lambda t, y, args, **kw: jnp.sqrt(jnp.sum(y[:3] * y[:3])) - min_radius_km,
                          root_finder=optx.Newton(rtol=1e-12, atol=1e-9))

    def one(y0, args):
        sol = diffrax.diffeqsolve(term, solver, t0=0.0, t1=ts[-1], dt0=None, y0=y0, args=args,
                                  saveat=diffrax.SaveAt(ts=ts, t1=True), event=event, max_steps=max_steps,
                                  stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol), throw=False)
        hit = sol.result == diffrax.RESULTS.event_occurred
        status = jnp.where(sol.result == diffrax.RESULTS.successful, OK,
                           jnp.where(hit, IMPACT, jnp.where(sol.result == diffrax.RESULTS.max_steps_reached,
                                                            MAX_STEPS, FAILED)))
        # diffrax stores the ts it reached, then the final state (t1=True), then inf: the final entry
        # sits right after the last reached output time
        last = jnp.sum(jnp.isfinite(sol.ts)) - 1
        last_t, last_y = sol.ts[last], sol.ys[last]
        reached = jnp.arange(ts.shape[0]) < last
        ys = jnp.where(reached[:, None], sol.ys[:-1], last_y)
        return ys, status, jnp.where(hit, last_t, jnp.inf)

    ys, status, t_event = jax.vmap(one)(state0.reshape(-1, 6), _lane_params(model, params, state0.shape[:-1]))
    lead = state0.shape[:-1]
    return PropagationResult(ys.reshape(lead + ts.shape + (6,)), status.reshape(lead), t_event.reshape(lead))


def propagate_with_events(state0, ts, model: ForceModel | None = None, *, min_radius_km: float | None = None,
                          solver: str = "dopri8", rtol: float = 1e-12, atol: float = 1e-12,
                          max_steps: int = 100_000, params: dict | None = None):
    """Like `propagate`, with an impact event and a status per lane instead of an exception or NaN.

    A lane whose radius falls below `min_radius_km` (default: the central body's radius; e.g. radius +
    100 km for an altitude threshold) stops there: status IMPACT, `event_t_s` the event time (Newton
    root of |r|^2 - r_min^2), and its later outputs hold the state at the event. A lane that exhausts
    `max_steps` reports MAX_STEPS (its later outputs hold its last state); the other lanes are unaffected.

    Args:
        state0: GCRF states (..., 6) [r, v] (km, km/s) at ts = 0; any leading shape.
        ts: output times (s from the model's epoch), one-dimensional, increasing, from 0 or later.
        model, solver, rtol, atol, max_steps, params: as in `propagate`.
        min_radius_km: the event's radius (default: the central body's radius).

    Returns:
        A `PropagationResult`: states (..., len(ts), 6), a `Status` per lane (OK, IMPACT, MAX_STEPS,
        FAILED) and the event time per lane (inf where none).

    Raises:
        ValueError: ts not increasing from 0 or later, state0 not (..., 6) or not finite, an unknown
            solver or parameter name."""
    model = DEFAULT_MODEL if model is None else model
    r_min = model.central.radius if min_radius_km is None else float(min_radius_km)
    ts_np = np.atleast_1d(np.asarray(ts, float))
    if ts_np.ndim != 1 or not np.all(np.diff(ts_np) >= 0) or ts_np[0] < 0 or not ts_np[-1] > 0:
        raise ValueError("ts must be one-dimensional, increasing, >= 0 and reach beyond 0")
    check_last_axis("state0", state0, 6)
    check_finite("state0", state0)
    get_solver(solver)
    return _propagate_events(f64(state0), f64(ts_np), model.check_params(params), model, solver.strip().lower(),
                             float(rtol), float(atol), int(max_steps), r_min)
