"""An impulse plan: the result type, its total delta-v as a differentiable function of the impulse times,
and the plan flown independently of how it was found (trajectories, states at burns, verification).

`fly_plan` applies the burns to the chaser and flies it, and the target beside it, in the problem's
dynamics with an integrator other than the optimiser's: `kepler` for two-body problems, adaptive Dopri8
at rtol = atol = 1e-12 (`propagate`) for a force model, where the optimiser uses fixed RK8 steps.
`verify_plan` checks the result: the miss at the final time (1 m and 1 mm/s; 10 m in a model with SRP and
its shadow, whose seconds-long penumbra the optimiser's fixed steps do not resolve), the impulse limit,
the final time, and the smallest radius along every arc after the first burn (sampled densely, refined
by a parabola through the three samples around the lowest).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics.forces import ForceModel
from ..dynamics.kepler import kepler
from ..dynamics.propagate import propagate
from .perturbed import ephemerides, evaluate_plan_in_model, steps_for_horizon
from .problem import RendezvousProblem, evaluate_plan

ONE_METRE = 1e-3  # km
ONE_MM_S = 1e-6  # km/s
# In a model with an eclipsed SRP the optimiser's fixed steps do not resolve the penumbra (seconds long in
# LEO): they drift by centimetres per LEO coast, metres at the end of a day-long transfer
SHADOW_MISS_KM = 1e-2
SAMPLES_PER_ARC = 2048  # one compiled shape for every arc; about 64 s apart on a 131,700 s arc
VERIFY_TOLERANCE = 1e-12  # rtol and atol of the adaptive integrator that reflies force-model plans
LIMIT_RTOL, RADIUS_RTOL = 1e-9, 1e-12  # rounding allowed on the impulse limit and on r_min


class Flight(NamedTuple):
    """A plan flown: arcs[k] = (ts (M,), chaser states (M, 6)) for the coast before burn 1 (k = 0) and
    after each burn k = 1..N-1; before (N, 6) the chaser just before each burn; final (6,) just after the
    last burn; target (6,) at the final time; target_arcs: the target at the same times as `arcs`."""

    arcs: list
    before: np.ndarray
    final: np.ndarray
    target: np.ndarray
    target_arcs: list


@dataclass
class RendezvousResult:
    """An impulse plan: times (N,) s from the epoch, dv (N, 3) km/s inertial, total_dv km/s, and checks."""

    problem: RendezvousProblem
    x: np.ndarray
    times: np.ndarray
    dv: np.ndarray
    total_dv: float
    feasible: bool
    verification: dict
    history: list = field(default_factory=list)  # (generation, best fitness, seconds)
    evaluations: int = 0
    seconds: float = 0.0
    flight: Flight | None = None  # the plan flown by `fly_plan`, as verified
    stage: dict = field(default_factory=dict)  # the perturbed stage: two-body start, its miss in the model, time
    settings: dict = field(default_factory=dict)  # the optimiser settings of the run, seed included

    @property
    def flown(self) -> np.ndarray:
        """(N,) bool: the burns with a non-zero delta-v. The others were removed (`local.without_small_burns`):
        the plan needs only the burns flown."""
        return np.any(np.asarray(self.dv) != 0.0, axis=1)


@partial(jax.jit, static_argnames="problem")
def total_dv_of_times(problem: RendezvousProblem, times, dv_free_rtn):
    """Total delta-v (km/s) of the plan with impulse times (N,) and free burns 1..N-2 (N-2, 3) in RTN km/s.

    Pure and differentiable: `jax.grad(total_dv_of_times, argnums=1)` gives d(total dv)/d(times). The final
    Lambert arc is the cheapest option at these times, as in the optimiser; for a problem in a force model
    every arc is flown in it and the final arc shot to the target there."""
    times = jnp.asarray(times, jnp.float64)
    n = problem.impulses
    if times.shape != (n,) or jnp.shape(dv_free_rtn) != (n - 2, 3):
        raise ValueError(f"expected times of shape ({n},) and free burns of shape ({n - 2}, 3), "
                         f"got {times.shape} and {jnp.shape(dv_free_rtn)}")
    x = problem.encode(times, dv_free_rtn)  # then the one evaluation path
    if isinstance(problem.dynamics, ForceModel):  # flown in the model, steps sized for the whole horizon
        return evaluate_plan_in_model(problem, x, steps_for_horizon(problem), ephemerides(problem)).total_dv
    return evaluate_plan(problem, x).total_dv


@partial(jax.jit, static_argnames="problem")
def grad_total_dv_wrt_times(problem: RendezvousProblem, times, dv_free_rtn):
    """d(total delta-v)/d(impulse times), (N,) in (km/s)/s, burns 1..N-2 held fixed in the RTN frame."""
    return jax.grad(total_dv_of_times, argnums=1)(problem, jnp.asarray(times, jnp.float64), dv_free_rtn)


@partial(jax.jit, static_argnames="mu")
def kepler_samples(state, t0, ts, mu):
    return kepler(state, ts - t0, mu)


def _samples(problem, state, t0, t1, samples):
    ts = np.linspace(t0, t1, samples)
    if t1 <= t0:
        return ts, np.broadcast_to(np.asarray(state, float), (samples, 6)).copy()
    if isinstance(problem.dynamics, ForceModel):
        xs = propagate(state, ts, problem.dynamics, t0_s=t0, rtol=VERIFY_TOLERANCE, atol=VERIFY_TOLERANCE)
    else:
        xs = kepler_samples(jnp.asarray(state, jnp.float64), t0, jnp.asarray(ts), problem.central.mu)
    return ts, np.asarray(xs)


def fly_plan(problem, times, dv, samples: int = SAMPLES_PER_ARC) -> Flight:
    """Apply the burns (times (N,) s, dv (N, 3) km/s inertial) and fly chaser and target in the problem's dynamics."""
    times, dv = np.asarray(times, float), np.asarray(dv, float)
    starts = np.concatenate([[0.0], times])
    arcs, target_arcs, before = [], [], []
    state, target = np.asarray(problem.chaser_state0, float), np.asarray(problem.target_state0, float)
    for k in range(len(times)):
        ts, xs = _samples(problem, state, starts[k], starts[k + 1], samples)
        arcs.append((ts, xs))
        _, ys = _samples(problem, target, starts[k], starts[k + 1], samples)
        target_arcs.append((ts, ys))
        target = ys[-1]
        before.append(xs[-1])
        state = xs[-1].copy()
        state[3:] += dv[k]
    return Flight(arcs, np.array(before), state, target, target_arcs)


def lowest_point(ts, radii) -> tuple[float, float]:
    """(radius, time) of the lowest point of a sampled arc: the vertex of the parabola through the three
    samples around the lowest one (the lowest sample itself at an end of the arc)."""
    i = int(np.argmin(radii))
    if i == 0 or i == len(radii) - 1:
        return float(radii[i]), float(ts[i])
    (t0, t1, _), (r0, r1, r2) = ts[i - 1:i + 2], radii[i - 1:i + 2]
    h = t1 - t0
    curvature = r0 - 2 * r1 + r2
    if curvature <= 0:
        return float(r1), float(t1)
    shift = 0.5 * h * (r0 - r2) / curvature
    return float(r1 - (r0 - r2) ** 2 / (8 * curvature)), float(t1 + shift)


def within_limits(problem, limit_violation, radius_violation):
    """Whether evaluated violations (km/s over the impulse limit, km below r_min) are only rounding, with
    the tolerances of `verify_plan`; NumPy arrays or floats."""
    return (np.asarray(limit_violation) <= problem.dv_max_km_s * LIMIT_RTOL) & \
        (np.asarray(radius_violation) <= problem.r_min_km * RADIUS_RTOL)


def cheapest_first(problem, plans) -> list[int]:
    """Indices of evaluated plans (a batched `PlanEvaluation` of NumPy arrays) by total delta-v, those within
    every limit (finite, and converged where the plan says) first."""
    clean = within_limits(problem, plans.limit_violation, plans.radius_violation) & np.isfinite(plans.total_dv)
    if plans.converged is not None:
        clean &= plans.converged
    return sorted(range(len(clean)), key=lambda i: (not clean[i], plans.total_dv[i]))


def verify_plan(problem, times, dv, flight: Flight | None = None) -> dict:
    """Fly the plan (see `fly_plan`) and check it against the problem: miss at t_N within 1 m and 1 mm/s
    (`miss_tolerance_km`: 10 m in a model with SRP and its shadow), every impulse within the limit, radius
    >= r_min along every arc after the first burn, final time within the horizon, times increasing.
    Returns the numbers and "ok"."""
    times, dv = np.asarray(times, float), np.asarray(dv, float)
    flight = fly_plan(problem, times, dv) if flight is None else flight
    lows = [lowest_point(ts, np.linalg.norm(xs[:, :3], axis=1)) for ts, xs in flight.arcs[1:]]
    r_low, t_low = min(lows) if lows else (np.inf, np.nan)
    norms = np.linalg.norm(dv, axis=1)
    out = {
        "dynamics": dynamics_name(problem.dynamics),
        "position_error_km": float(np.linalg.norm(flight.final[:3] - flight.target[:3])),
        "velocity_error_km_s": float(np.linalg.norm(flight.final[3:] - flight.target[3:])),
        "max_impulse_km_s": float(norms.max()),
        "min_radius_km": float(r_low),
        "min_radius_t_s": float(t_low),
        "final_time_s": float(times[-1]),
        "times_increasing": bool(np.all(np.diff(times) > 0) and times[0] >= 0),
        "miss_tolerance_km": miss_tolerance_km(problem.dynamics),
    }
    out["ok"] = bool(out["position_error_km"] <= out["miss_tolerance_km"] and out["velocity_error_km_s"] <= ONE_MM_S
                     and out["max_impulse_km_s"] <= problem.dv_max_km_s * (1 + LIMIT_RTOL)
                     and out["min_radius_km"] >= problem.r_min_km * (1 - RADIUS_RTOL)
                     and out["final_time_s"] <= problem.horizon_s * (1 + 1e-12) and out["times_increasing"])
    return out


def miss_tolerance_km(dynamics) -> float:
    """The largest position miss at the final time that `verify_plan` accepts in these dynamics."""
    srp = getattr(dynamics, "srp", None)
    return SHADOW_MISS_KM if srp is not None and srp.shadow else ONE_METRE


def dynamics_name(dynamics) -> str:
    """"two-body", or a short description of a force model ("J2", "(20, 20) + sun + moon + drag + srp")."""
    if not isinstance(dynamics, ForceModel):
        return "two-body"
    parts = [str(dynamics.gravity) if dynamics.gravity is not None else "point mass", *dynamics.third_bodies]
    parts += [name for name in ("drag", "srp") if getattr(dynamics, name) is not None]
    parts += ["relativity"] if dynamics.relativity else []
    return " + ".join(parts)


def dynamics_dict(problem) -> dict:
    """Everything needed to fly the plan again: the model's fields and the constants it used."""
    central = problem.central
    out = {"model": dynamics_name(problem.dynamics), "central": central.name, "mu_km3_s2": central.mu,
           "frame": "GCRF", "time_scale": "UTC epoch, SI seconds"}
    model = problem.dynamics
    if not isinstance(model, ForceModel):
        return out
    out.update(epoch=model.epoch, third_bodies=list(model.third_bodies), ephemeris=model.ephemeris,
               relativity=model.relativity, user_terms=len(model.extra))
    if isinstance(model.gravity, str):
        out.update(gravity=model.gravity, zonal=list(central.zonal[: model.zonal_degree - 1]),
                   zonal_reference_radius_km=central.gravity_radius, pole="GCRF z axis")
    elif isinstance(model.gravity, tuple):
        f = model._field
        out.update(gravity=list(model.gravity), field=f.name or "EIGEN-6S", field_mu_km3_s2=f.mu,
                   field_reference_radius_km=f.radius, body_frame="ITRF (IAU 2006/2000A, IERS EOP)")
    else:
        out.update(gravity=None)
    if model.drag is not None:
        out["drag"] = {"cd_area_over_mass_m2_kg": model.drag.cd_area_over_mass_m2_kg, "density": model.drag.density,
                       "harris_priester_n": model.drag.harris_priester_n}
    if model.srp is not None:
        out["srp"] = {"cr_area_over_mass_m2_kg": model.srp.cr_area_over_mass_m2_kg, "shadow": model.srp.shadow}
    return out
