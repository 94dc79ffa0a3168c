"""The multi-impulse rendezvous problem: decision vector <-> impulse plan, total delta-v and constraints.

A passive target and an active chaser, both given by inertial states at t = 0 (the epoch). A plan of
N impulses (N >= 2, static): the chaser coasts on its orbit until t_1 and burns; between burns it
coasts on two-body conics; burns 1..N-2 are free; burn N-1 puts it on a Lambert arc that reaches the
target's position at t_N, and burn N matches the target's velocity there. Every arc between burns may
run any number of revolutions (a coast is just Kepler motion); the final Lambert arc is chosen, per
candidate, as the cheapest of 0..max_revs revolutions, both branches.

Decision vector x (D = 2N - 1 + 3(N - 2) entries, all well scaled, bounds in `bounds()`):
  x[0]             s in [0.05, 1]: final time t_N = s * horizon_s
  x[1 : N+1]       w_0..w_{N-1} in [0.02, 1]: relative lengths of the initial coast (w_0) and of the N-1
                   intervals between burns; intervals = t_N * w / sum(w)
  x[N+1 :]         for burns 1..N-2, three components each in [-1, 1] along radial, along-track and
                   cross-track (RTN) directions at the burn, in units of the impulse limit; a vector u
                   longer than 1 is scaled back to the unit ball, so |dv| <= dv_max holds by construction
Units everywhere: km, s, km/s. The two Lambert-determined burns carry the impulse limit as a penalty.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._array import f64, norm
from ..constants import EARTH, Body
from ..dynamics.forces import ForceModel
from ..dynamics.kepler import arc_min_radius, kepler
from ..time import DEFAULT_EPOCH
from ..lambert import lambert_izzo

PENALTY_WEIGHT = 10.0  # (km/s of fitness) per km/s of impulse-limit excess and per 1000 km below r_min
_INVALID_DV = 1e3  # km/s standing in for a missing Lambert solution


@dataclass(frozen=True)
class RendezvousProblem:
    """Chaser and target states (km, km/s, inertial) at the epoch; N impulses within horizon_s seconds.

    dv_max_km_s: limit on each impulse; r_min_km: minimum radius along every arc after the first burn
    (default: central body radius + 200 km); max_revs: revolutions allowed on the final
    Lambert arc; dynamics: "two-body" or a `ForceModel` (re-anchored to `epoch` and `central`) in which
    both spacecraft move and the plan is optimised and verified. Frozen and hashable (states as tuples)
    so that it is a static argument under jit."""

    chaser_state0: tuple
    target_state0: tuple
    impulses: int = 8
    horizon_s: float = 131700.0
    dv_max_km_s: float = 1.0
    r_min_km: float | None = None
    epoch: str = DEFAULT_EPOCH
    central: Body = EARTH
    max_revs: int = 1
    penalty_weight: float = PENALTY_WEIGHT
    name: str = field(default="rendezvous", compare=False)
    dynamics: object = "two-body"

    def __post_init__(self):
        for label in ("chaser_state0", "target_state0"):
            v = np.asarray(getattr(self, label), float)
            if v.shape != (6,) or not np.all(np.isfinite(v)) or np.linalg.norm(v[:3]) == 0:
                raise ValueError(f"{label} must be 6 finite numbers [x, y, z, vx, vy, vz] with a non-zero position")
            object.__setattr__(self, label, tuple(float(a) for a in v))
        if isinstance(self.impulses, bool) or not isinstance(self.impulses, (int, np.integer)) or self.impulses < 2:
            raise ValueError(f"impulses must be an integer >= 2 (the last two burns make the final Lambert arc), "
                             f"got {self.impulses!r}")
        if not (np.isfinite(self.horizon_s) and self.horizon_s > 0):
            raise ValueError(f"horizon_s must be positive, got {self.horizon_s}")
        if not (np.isfinite(self.dv_max_km_s) and self.dv_max_km_s > 0):
            raise ValueError(f"dv_max_km_s (impulse limit) must be positive, got {self.dv_max_km_s}")
        if self.r_min_km is None:
            object.__setattr__(self, "r_min_km", self.central.radius + 200.0)
        if not self.r_min_km > 0:
            raise ValueError(f"r_min_km must be positive, got {self.r_min_km}")
        if isinstance(self.max_revs, bool) or not isinstance(self.max_revs, (int, np.integer)) or self.max_revs < 0:
            raise ValueError(f"max_revs must be a non-negative integer, got {self.max_revs!r}")
        for label in ("chaser_state0", "target_state0"):
            r = float(np.linalg.norm(getattr(self, label)[:3]))
            if r <= self.central.radius:
                raise ValueError(f"{label} is {r:.1f} km from the centre of {self.central.name}, inside it (radius "
                                 f"{self.central.radius:.1f} km): positions are in km from the body's centre")
        object.__setattr__(self, "dynamics", self._anchored_dynamics())
        t_min = self.lower_bound_time_s()
        if t_min > self.horizon_s:
            raise ValueError(f"horizon_s {self.horizon_s:g} s is too short: the chaser, {self._separation_km():.0f} km from "
                             f"the target, needs at least {t_min:.0f} s to reach it even at the highest speed "
                             f"{self.impulses} impulses of {self.dv_max_km_s} km/s allow")
        bound = self.lower_bound_dv()
        if bound > self.impulses * self.dv_max_km_s:
            raise ValueError(f"the impulse limit {self.dv_max_km_s} km/s is too small for any plan of {self.impulses} "
                             f"impulses: they give at most {self.impulses * self.dv_max_km_s:.3f} km/s, and this "
                             f"transfer needs at least {bound:.3f} km/s (lower bound)")

    def _anchored_dynamics(self):
        """The dynamics checked, a force model re-anchored to this problem's epoch and central body, with
        its tables covering the horizon."""
        if isinstance(self.dynamics, str):
            if self.dynamics != "two-body":
                raise ValueError(f"dynamics must be \"two-body\" or a homa_jax.ForceModel, got {self.dynamics!r}")
            return self.dynamics
        if not isinstance(self.dynamics, ForceModel):
            raise ValueError(f"dynamics must be \"two-body\" or a homa_jax.ForceModel, got {type(self.dynamics).__name__}")
        model = self.dynamics
        span = (min(model.table_span_days[0], -1.0), max(model.table_span_days[1], self.horizon_s / 86400.0 + 1.0))
        if model.epoch != self.epoch or model.central != self.central or span != tuple(model.table_span_days):
            model = replace(model, epoch=self.epoch, central=self.central, table_span_days=span)
        return model

    # ---- layout -------------------------------------------------------------------------------
    @property
    def dimension(self) -> int:
        n = self.impulses
        return 1 + n + 3 * (n - 2)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        n = self.impulses
        lo = np.concatenate([[0.05], np.full(n, 0.02), np.full(3 * (n - 2), -1.0)])
        hi = np.concatenate([[1.0], np.ones(n), np.ones(3 * (n - 2))])
        return lo, hi

    def lower_bound_dv(self) -> float:
        """A lower bound on the total delta-v of any plan (km/s), from energy and angular momentum.

        An impulse dv changes the specific energy by at most |dv| (v + |dv|/2) and the angular momentum
        vector by at most r |dv|; with v <= sqrt(2 mu / r_min) and r limited by both orbits' apoapses,
        the total |dv| must cover both differences. A coarse bound, used only to refuse hopeless limits."""
        mu = self.central.mu
        xc, xt = np.asarray(self.chaser_state0), np.asarray(self.target_state0)
        (ec, _, apo_c), (et, _, apo_t) = _energy_and_apsides(xc, mu), _energy_and_apsides(xt, mu)
        r_max = max(apo_c, apo_t)
        v_max = np.sqrt(2 * mu / self.r_min_km)
        d_energy = abs(et - ec)
        dv_energy = -v_max + np.sqrt(v_max**2 + 2 * d_energy)  # solves dv (v_max + dv/2) = dE
        dh = np.linalg.norm(np.cross(xt[:3], xt[3:]) - np.cross(xc[:3], xc[3:]))
        dv_h = dh / r_max if np.isfinite(r_max) else 0.0
        return float(max(dv_energy, dv_h))

    def _separation_km(self) -> float:
        return float(np.linalg.norm(np.subtract(self.chaser_state0[:3], self.target_state0[:3])))

    def lower_bound_time_s(self) -> float:
        """A lower bound on the time any plan needs to meet the target (s), from the highest speeds possible.

        Above a radius r_low a speed is at most sqrt(2 E + 2 mu / r_low); an impulse dv raises that bound
        by exactly dv (energy grows by at most dv (v + dv / 2)), so the chaser never moves faster than its
        initial bound plus N dv_max, the target never faster than its own bound, and their separation
        closes at most at the sum. r_low is the lowest of r_min and both orbits' perigees. Coarse: it
        refuses only hopeless horizons."""
        mu = self.central.mu
        (ec, pc, _), (et, pt, _) = (_energy_and_apsides(np.asarray(x), mu) for x in (self.chaser_state0, self.target_state0))
        r_low = max(min(self.r_min_km, pc, pt), 1e-9)
        v_chaser = np.sqrt(max(0.0, 2 * ec + 2 * mu / r_low)) + self.impulses * self.dv_max_km_s
        v_target = np.sqrt(max(0.0, 2 * et + 2 * mu / r_low))
        return float(self._separation_km() / (v_chaser + v_target))

    def free_burn_columns(self, k: int) -> slice:
        """The columns of x holding free burn k (0-based: burns 0..N-3 are free)."""
        return slice(self.impulses + 1 + 3 * k, self.impulses + 4 + 3 * k)

    def bounds_keeping_removed(self, x) -> tuple[np.ndarray, np.ndarray]:
        """`bounds()` for candidates x (..., D), with each free burn that is exactly zero in x (a removed burn,
        see `local.without_small_burns`) pinned at zero, so that no later stage brings it back."""
        x = np.asarray(x, float)
        lo, hi = (np.broadcast_to(b, x.shape).copy() for b in self.bounds())
        for k in range(self.impulses - 2):
            cols = self.free_burn_columns(k)
            removed = np.all(x[..., cols] == 0.0, axis=-1, keepdims=True)
            lo[..., cols] = np.where(removed, 0.0, lo[..., cols])
            hi[..., cols] = np.where(removed, 0.0, hi[..., cols])
        return lo, hi

    # ---- encoding and decoding -------------------------------------------------------------
    def encode(self, times, dv_free_rtn):
        """The decision vector (D,) of impulse times (N,) s and free burns 1..N-2 (N-2, 3) RTN km/s, which
        `decode_times` and `free_impulses_rtn` decode to them (burns within the impulse limit)."""
        times = jnp.asarray(times, jnp.float64)
        intervals = jnp.diff(jnp.concatenate([jnp.zeros(1), times]))
        u = jnp.asarray(dv_free_rtn, jnp.float64).reshape(-1) / self.dv_max_km_s
        return jnp.concatenate([jnp.atleast_1d(times[-1] / self.horizon_s), intervals / times[-1], u])

    def decode_times(self, x):
        """Impulse times (..., N) in seconds from the epoch."""
        n = self.impulses
        t_final = x[..., 0] * self.horizon_s
        w = x[..., 1 : n + 1]
        intervals = t_final[..., None] * w / jnp.sum(w, axis=-1, keepdims=True)
        return jnp.cumsum(intervals, axis=-1)

    def free_impulses_rtn(self, x):
        """Burns 1..N-2 in RTN components (..., N-2, 3), km/s, projected into the impulse-limit ball."""
        n = self.impulses
        u = x[..., n + 1 :].reshape(x.shape[:-1] + (n - 2, 3))  # free burn k in `free_burn_columns(k)`
        scale = jnp.maximum(1.0, norm(u, keepdims=True))
        return self.dv_max_km_s * u / scale


def _energy_and_apsides(x, mu):
    """Specific energy, perigee and apogee radii (inf for open orbits) of the conic through state x (6,)."""
    e = 0.5 * x[3:] @ x[3:] - mu / np.linalg.norm(x[:3])
    h = np.linalg.norm(np.cross(x[:3], x[3:]))
    ecc = np.sqrt(max(0.0, 1 + 2 * e * h * h / mu**2))
    a = -mu / (2 * e) if e < 0 else np.inf
    return e, h * h / (mu * (1 + ecc)), a * (1 + ecc)


def rtn_basis(state):
    """Unit vectors (..., 3) radial, along-track (h x r) and cross-track (h = r x v) at states (..., 6)."""
    r, v = state[..., :3], state[..., 3:]
    ur = r / norm(r, keepdims=True)
    h = jnp.cross(r, v)
    un = h / norm(h, keepdims=True)
    return ur, jnp.cross(un, ur), un


def rtn_to_inertial(state, dv_rtn):
    ur, ut, un = rtn_basis(state)
    return dv_rtn[..., 0:1] * ur + dv_rtn[..., 1:2] * ut + dv_rtn[..., 2:3] * un


class PlanEvaluation(NamedTuple):
    """One candidate evaluated (a pytree: batched under vmap). Times (N,) s from the epoch, dv (N, 3) km/s
    inertial, dv_norm (N,), total_dv km/s, fitness (total_dv + penalties), limit_violation (km/s over the
    impulse limit, summed), radius_violation (km below r_min, the worst arc), states_before (N, 6) the
    chaser just before each burn. Two-body plans say which final arc was chosen (final_revs, final_right,
    final_prograde); plans flown in a force model give the shooting's final_miss_km and converged."""

    times: jax.Array
    dv: jax.Array
    dv_norm: jax.Array
    total_dv: jax.Array
    fitness: jax.Array
    limit_violation: jax.Array
    radius_violation: jax.Array
    states_before: jax.Array
    final_revs: jax.Array | None = None
    final_right: jax.Array | None = None
    final_prograde: jax.Array | None = None
    final_miss_km: jax.Array | None = None
    converged: jax.Array | None = None


# by name in a program stored with jax.export (the optimiser's refinement returns plans)
jax.export.register_namedtuple_serialization(PlanEvaluation, serialized_name="homa_jax.PlanEvaluation")


def final_arc_groups(max_revs: int) -> list:
    """The options of the final Lambert arc, one group per solver: [(revs, right branch, prograde)] with one
    entry per option in each, zero revolutions first, then every multi-revolution option (a single compiled
    solver for any max_revs). revs is the solver's argument: 0, or an array of the options' revolutions."""
    groups = [(0, np.array([False, False]), np.array([True, False]))]
    multi = [(m, right, pro) for m in range(1, max_revs + 1) for right in (False, True) for pro in (True, False)]
    if multi:
        revs, right, pro = (np.array(column) for column in zip(*multi))
        groups.append((revs.astype(float), right, pro))
    return groups


def evaluate_plan(problem: RendezvousProblem, x, penalty_weight=None):
    """Everything about one decoded candidate (x of shape (D,); vmap for populations), as a `PlanEvaluation`
    with the chosen final arc's revolutions, branch and direction. penalty_weight overrides the problem's
    (refinement uses a stiffer one so that it ends feasible)."""
    weight = problem.penalty_weight if penalty_weight is None else penalty_weight
    return evaluate_plan_weights(problem, x, (weight,))[0]


def evaluate_plan_weights(problem: RendezvousProblem, x, weights) -> tuple:
    """`evaluate_plan` at each penalty weight of `weights`, sharing the flights and Lambert solutions (the
    weight only chooses the final arc and scales the penalties): one `PlanEvaluation` per weight."""
    mu = problem.central.mu
    n = problem.impulses
    x = f64(x)
    times = problem.decode_times(x)
    dv_free = problem.free_impulses_rtn(x)
    # the chaser's first coast and the target's whole flight in one two-lane Kepler call
    starts = kepler(jnp.stack([jnp.asarray(problem.chaser_state0), jnp.asarray(problem.target_state0)]),
                    jnp.stack([times[0], times[-1]]), mu)
    target_final = starts[1]

    def free_burn(state, burn):  # burn k of 1..N-2, then the coast to the next burn: one compiled body
        dv_rtn, dt = burn
        dv = rtn_to_inertial(state, dv_rtn)
        after = state.at[3:].add(dv)
        end = kepler(after, dt, mu)
        return end, (state, dv, jnp.maximum(0.0, problem.r_min_km - arc_min_radius(after, dt, mu, end)))

    state, (before_free, dv_free_inertial, radius_short) = jax.lax.scan(free_burn, starts[0],
                                                                         (dv_free, jnp.diff(times)[: n - 2]))
    tof = times[-1] - times[-2]
    r1, r2 = state[:3], target_final[:3]
    # every option of the final arc, (revs, right branch, prograde), one lane each, in two Lambert calls (zero
    # and multi-revolution): the solver is compiled twice instead of once per option
    groups = final_arc_groups(problem.max_revs)
    d1s, d2s, v1s, v2s, pen_rs, pen_vs, oks = [], [], [], [], [], [], []
    for revs, right, prograde in groups:
        r1_lanes = jnp.broadcast_to(r1, (len(right), 3))
        v1, v2, ok = lambert_izzo(r1_lanes, r2, tof, mu, revs, prograde, right)
        # zero (not NaN) where there is no solution: a NaN would poison the gradient through the mask
        v1, v2 = jnp.where(ok[:, None], v1, 0.0), jnp.where(ok[:, None], v2, 0.0)
        d1 = norm(v1 - state[3:])
        d2 = norm(target_final[3:] - v2)
        r_low = arc_min_radius(jnp.concatenate([r1_lanes, v1], axis=-1), tof, mu, jnp.concatenate([
            jnp.broadcast_to(r2, r1_lanes.shape), v2], axis=-1))
        pen_rs.append(jnp.maximum(0.0, problem.r_min_km - r_low))
        pen_vs.append(jnp.maximum(0.0, d1 - problem.dv_max_km_s) + jnp.maximum(0.0, d2 - problem.dv_max_km_s))
        d1s.append(d1)
        d2s.append(d2)
        v1s.append(v1)
        v2s.append(v2)
        oks.append(ok)
    d1, d2, pen_r, pen_v, ok = (jnp.concatenate(a) for a in (d1s, d2s, pen_rs, pen_vs, oks))
    arc_radius_short = jnp.where(ok, pen_r, 0.0)
    v1_all, v2_all = jnp.concatenate(v1s), jnp.concatenate(v2s)
    option_revs, option_right, option_prograde = (
        jnp.asarray(np.concatenate([np.broadcast_to(g[k], g[1].shape) for g in groups])) for k in range(3))
    option_revs = option_revs.astype(int)
    plans = []
    for weight in weights:
        best = jnp.argmin(jnp.where(ok, d1 + d2 + weight * (pen_v + pen_r / 1000.0), _INVALID_DV))
        v1, v2 = v1_all[best], v2_all[best]
        dv = jnp.concatenate([dv_free_inertial, jnp.stack([v1 - state[3:], target_final[3:] - v2])])
        dv_norm = norm(dv)
        total = jnp.sum(dv_norm)
        limit_violation = jnp.sum(jnp.maximum(0.0, dv_norm - problem.dv_max_km_s))
        # coasts and final arc
        radius_violation = jnp.max(jnp.append(radius_short, arc_radius_short[best]))
        fitness = total + weight * (limit_violation + radius_violation / 1000.0)
        fitness = jnp.where(jnp.isfinite(fitness), jnp.minimum(fitness, _INVALID_DV), _INVALID_DV)
        plans.append(PlanEvaluation(times, dv, dv_norm, total, fitness, limit_violation, radius_violation,
                                    jnp.concatenate([before_free, jnp.stack([state, jnp.concatenate([r2, v2])])]),
                                    final_revs=option_revs[best], final_right=option_right[best],
                                    final_prograde=option_prograde[best]))
    return tuple(plans)


def fitness(problem: RendezvousProblem, x):
    """Penalised total delta-v (km/s) of decision vectors x (..., D)."""
    f = lambda xi: evaluate_plan(problem, xi).fitness
    flat = jnp.reshape(f64(x), (-1, problem.dimension))
    return jax.vmap(f)(flat).reshape(jnp.shape(x)[:-1])
