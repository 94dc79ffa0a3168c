"""The rendezvous plan evaluated in a force model: the same decision vector as the two-body problem,
flown through the differentiable fixed-step propagator, with the final arc from `lambert_perturbed`.

The chaser coasts before burn 1 and the target flies to t_N on ephemerides gridded once per problem
(`dynamics.flight.Ephemeris`); every arc between burns is an RK8 flight of a static number of steps
(`ModelSteps`; all arcs in one scan, `fly_arcs`), and the lowest radius along it is constrained; burn
N-1 is found by shooting from the cheapest two-body option, so that the plan meets the target in the
model itself. Gradients flow through the flights and the shooting's implicit derivatives.

The refinement's gradient steps fly `gradient_model(model)`: the model itself for point mass and zonal
fields, and its zonal part for models with tabulated terms (a full field, Sun, Moon, drag, SRP), whose
gradients cost tens of times more; the refined plans are then shot again, and verified, in the model.
The ephemerides and the model's tables are arguments of the compiled programs, not constants in them:
the same problem at another epoch compiles nothing again.
"""
from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._array import f64, norm
from ..dynamics.flight import Ephemeris, ephemeris, ephemeris_at, fly, fly_arcs
from ..dynamics.forces import ForceModel, rows_acceleration
from ..lambert import lambert_izzo
from ..lambert.perturbed import shoot, steps_for
from .problem import PlanEvaluation, final_arc_groups, rtn_to_inertial

STEP_S = 120.0  # RK8 step of the optimiser's flights at STEP_RADIUS_KM (4 mm over 36 h there in J2)
STEP_RADIUS_KM = 7000.0
NEWTON_TOL_KM = 1e-6
NEWTON_MAX_ITER = 12
_INVALID_DV = 1e3
_MARGIN = 1.3  # arcs may grow by this much during refinement before their steps exceed STEP_S


class ModelSteps(NamedTuple):
    """Static RK8 step counts: one per arc between burns 1..N-1, and the final arc's."""

    arcs: tuple
    final: int


def steps_for_horizon(problem) -> ModelSteps:
    """Steps that hold for any plan within the horizon (the safe default for one-off evaluations)."""
    n = steps_for(problem.horizon_s, STEP_S)
    return ModelSteps((n,) * (problem.impulses - 2), n)


def steps_for_candidates(problem, plans) -> ModelSteps:
    """Steps sized for candidates whose two-body plans (`evaluate_plan`, batched over K) are given, with room
    for the arcs to grow: each arc's step is STEP_S scaled by (perigee radius / STEP_RADIUS_KM)^1.5, the
    time scale of its fastest part."""
    times, before, dv = (np.asarray(a) for a in (plans.times, plans.states_before, plans.dv))
    after = before[:, :-1].copy()
    after[..., 3:] += dv[:, :-1]
    mu = problem.central.mu
    h = np.linalg.norm(np.cross(after[..., :3], after[..., 3:]), axis=-1)
    r, v2 = np.linalg.norm(after[..., :3], axis=-1), np.sum(after[..., 3:] ** 2, axis=-1)
    ecc = np.sqrt(np.maximum(0.0, 1.0 + (v2 - 2 * mu / r) * h * h / mu**2))
    perigee = np.maximum(h * h / (mu * (1.0 + ecc)), problem.central.radius)
    step = STEP_S * (perigee / STEP_RADIUS_KM) ** 1.5
    spans = np.minimum(np.diff(times, axis=-1) * _MARGIN, problem.horizon_s)
    counts = [steps_for(float(np.max(spans[:, k] / step[:, k])), 1.0) for k in range(spans.shape[1])]
    return ModelSteps(tuple(counts[:-1]), counts[-1])


def gradient_model(model: ForceModel) -> ForceModel:
    """The model the refinement's gradient steps fly for a problem in `model`: the model itself for point
    mass and zonal terms, else the same central body and epoch with its zonal terms (J2 for a (degree,
    order) field) and nothing else."""
    if rows_acceleration(model) is not None:
        return model
    gravity = model.gravity if isinstance(model.gravity, str) else ("J2" if model.gravity is not None else None)
    return ForceModel(central=model.central, epoch=model.epoch, gravity=gravity)


_grid = jax.jit(ephemeris, static_argnums=(2, 3))  # the model's tables are arguments: one program for every epoch


@lru_cache(maxsize=8)
def ephemerides(problem) -> tuple[Ephemeris, Ephemeris]:
    """The chaser's initial orbit and the target, flown in the model over the horizon."""
    with jax.ensure_compile_time_eval():  # concrete arrays even when first asked for under a trace
        return tuple(_grid(problem.dynamics, jnp.asarray(x), problem.horizon_s, STEP_S)
                     for x in (problem.chaser_state0, problem.target_state0))


def evaluate_plan_in_model(problem, x, steps: ModelSteps, eph: tuple[Ephemeris, Ephemeris], penalty_weight=None,
                           model=None):
    """As `problem.evaluate_plan`, flown in `model` (default problem.dynamics; one candidate x (D,); vmap for
    populations). A model passed in carries its tables as arguments of the caller's program.

    The `PlanEvaluation` has `final_miss_km` (the shooting's miss at the target) and `converged`; a
    candidate whose final arc does not converge gets the fitness of a missing Lambert solution."""
    model = problem.dynamics if model is None else model
    weight = problem.penalty_weight if penalty_weight is None else penalty_weight
    x = f64(x)
    times = problem.decode_times(x)
    dv_free = problem.free_impulses_rtn(x)
    state = ephemeris_at(model, eph[0], times[0])
    before, dvs, lows = jnp.zeros((0, 6)), jnp.zeros((0, 3)), jnp.zeros(0)
    if steps.arcs:
        before, dvs, lows, state = fly_arcs(model, state, times[:-1], steps.arcs,
                                            lambda k, y: rtn_to_inertial(y, dv_free[k]))
    target = ephemeris_at(model, eph[1], times[-1])
    r1, r2, t0, tof = state[:3], target[:3], times[-2], times[-1] - times[-2]
    guess = _cheapest_two_body_start(problem, state, target, tof)
    v1, v2, miss = shoot(model, steps.final, NEWTON_TOL_KM, NEWTON_MAX_ITER, r1, r2, t0, tof, guess)
    converged = (miss <= NEWTON_TOL_KM) & jnp.all(jnp.isfinite(v1))
    v1, v2 = jnp.where(converged, v1, guess), jnp.where(converged, v2, target[3:])
    _, r_low = fly(model, jnp.concatenate([r1, v1]), t0, tof, steps.final)
    dv = jnp.concatenate([dvs, jnp.stack([v1 - state[3:], target[3:] - v2])])
    before = jnp.concatenate([before, jnp.stack([state, jnp.concatenate([r2, v2])])])
    dv_norm = norm(dv)
    total = jnp.sum(dv_norm)
    limit_violation = jnp.sum(jnp.maximum(0.0, dv_norm - problem.dv_max_km_s))
    radius_violation = jnp.maximum(0.0, problem.r_min_km - jnp.min(jnp.append(lows, r_low)))
    fitness = total + weight * (limit_violation + radius_violation / 1000.0)
    fitness = jnp.where(converged & jnp.isfinite(fitness), jnp.minimum(fitness, _INVALID_DV), _INVALID_DV)
    return PlanEvaluation(times, dv, dv_norm, total, fitness, limit_violation, radius_violation, before,
                          final_miss_km=miss, converged=converged)


def _cheapest_two_body_start(problem, state, target, tof):
    """v1 of the cheapest two-body option (revs, branch, direction) from state to the target's position,
    the shooting's start; its choice is not differentiated."""
    state, target, tof = (jax.lax.stop_gradient(a) for a in (state, target, tof))
    mu = problem.central.mu
    starts, costs = [], []
    for revs, right, pro in final_arc_groups(problem.max_revs):
        r1 = jnp.broadcast_to(state[:3], (len(right), 3))
        v1, v2, ok = lambert_izzo(r1, target[:3], tof, mu, revs, pro, right)
        cost = norm(v1 - state[3:]) + norm(target[3:] - v2)
        costs.append(jnp.where(ok & jnp.isfinite(cost), cost, jnp.inf))
        starts.append(jnp.where(ok[:, None], v1, state[3:]))
    return jnp.concatenate(starts)[jnp.argmin(jnp.concatenate(costs))]
