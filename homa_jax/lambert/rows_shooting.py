"""Shooting for Lambert's problem in point mass and zonal models, the whole batch at once.

The batch is held as rows (7, N), the layout in which XLA's CPU code runs fastest: position, velocity and
time. A flight takes equal RK8 steps in Sundman's variable s, dt = |r| ds / sqrt(mu) (on a two-body arc s
is the universal anomaly), so that steps are short near the perigee and long far out, where fixed steps
in time waste work. The unknowns are the departure velocity and the span of s: the flight must end at r2
at t = tof, four equations (the time one scaled by the arrival speed, in km). Newton steps fly in
COARSENING times fewer steps, with the derivatives of the end by the four unknowns: far from the root the
coarse flight's error does not matter. A flight with derivatives costs about ten without, so the first
step comes from the two-body arc's Jacobian (in closed form), and a lane takes derivatives only until it
lands within JAC_KM, and again whenever a flight fails to shrink its miss CONTRACTION-fold: near the root
the step from older derivatives is as good. Once a lane's coarse flight misses by less than NEAR_KM, chord
steps (full flights of the state alone, with the last Jacobian) take it to tol_km: every miss reported is
a full flight's. Far from the root a full Newton step can throw the arc further off (a perigee pass in J2
turns a 24-hour, e = 0.8 transfer by thousands of km): a flight that neither lowers the miss nor lands
within NEAR_KM is not kept, and the step from the last point kept is halved (a backtracking line search).

From Python the lanes go in parts of PART_LANES (a part's stages and sensitivities stay in a core's
caches), side by side on the cores, and after each round of at most ROUND_FLIGHTS flights the lanes still
iterating are gathered into new parts: a few slow lanes never keep the others flying. A part flies with
derivatives if any of its lanes asks for them, so lanes that ask go in parts of their own. A lane's
arithmetic does not depend on its part or round. Under the caller's trace the same iteration runs on the
whole batch, every Newton flight with derivatives (one program less to compile), and the derivatives of
the solution come from the implicit function theorem (`rows_shoot`).
"""
from __future__ import annotations

from functools import lru_cache, partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ..compiled import fine_bucket, on_threads, pad_lanes, wide_vector_options
from ..dynamics.kepler import arc_universal_anomaly, at_universal_anomaly
from ..dynamics.rk8 import rk8_step, rk8_step_unrolled

MAX_STEP_KM_S = 1.0  # longest Newton step on v1: far from the root a full step can overshoot wildly
NEAR_KM = 1e-2
COARSENING, COARSE_MIN_STEPS = 4, 32  # Newton's flights: a quarter of the steps, 32 at least
PART_LANES, ROUND_FLIGHTS = 128, 4
JAC_KM, CONTRACTION = 300.0, 0.3
DONE, NEWTON, CHORD = 0, 1, 2  # the phases of a lane from Python


def _steps(step, steps, y):
    """y after `steps` calls of step: a static number for every lane (differentiable), or a traced count
    per lane (N,), each lane left as it is once it has its own."""
    if isinstance(steps, int):
        return lax.scan(lambda y_, _: (step(y_), None), y, None, length=steps)[0]
    return lax.fori_loop(0, jnp.max(steps), lambda k, y_: jnp.where(k < steps, step(y_), y_), y)


def _sundman_field(acceleration, mu):
    """d/ds of the rows Y = (r, v, t) (7, N) with dt/ds = |r| / sqrt(mu)."""
    sqrt_mu = float(np.sqrt(mu))

    def field(s, y):
        w = jnp.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2]) / sqrt_mu
        a = acceleration(y[0], y[1], y[2])
        return jnp.stack([w * y[3], w * y[4], w * y[5], w * a[0], w * a[1], w * a[2], w])
    return field


def flight(acceleration, mu, steps, y, span, rk8=rk8_step_unrolled):
    """The rows (r, v, t) (7, N) after `steps` RK8 steps of span / steps (N,) in s from the states y (6, N)
    at t = 0; rk8: the stages written out (the fastest) or in a loop (`rk8_step`: far quicker to compile)."""
    field = _sundman_field(acceleration, mu)
    h = span / steps
    y0 = jnp.concatenate([y, jnp.zeros_like(span)[None]])
    return _steps(lambda y_: rk8(field, 0.0, y_, h), steps, y0)


def flight_and_sensitivity(acceleration, mu, steps, r1, v1, span, rk8=rk8_step_unrolled):
    """(the rows (7, N) at the end of the flight from (r1, v1), d of them by v1 and span (4, 7, N)); rk8 as in
    `flight`."""
    return _with_derivatives(lambda v, s: flight(acceleration, mu, steps, jnp.concatenate([r1, v]), s, rk8), v1, span)


def _with_derivatives(end, v1, span):
    """(end(v1, span), its derivatives by the four unknowns, v1 (3, N) and span (N,), stacked first), by
    forward mode."""
    n = span.shape[0]
    tangents = jnp.zeros((4, 4, n), span.dtype).at[jnp.arange(4), jnp.arange(4)].set(1.0)
    return jax.vmap(lambda t: jax.jvp(end, (v1, span), (t[:3], t[3])), out_axes=(None, 0))(tangents)


def coarse(steps):
    """The steps of Newton's flights: COARSENING times fewer, COARSE_MIN_STEPS at least (or all of them)."""
    if isinstance(steps, int):
        return min(steps, max(COARSE_MIN_STEPS, -(-steps // COARSENING)))
    return jnp.minimum(steps, jnp.maximum(COARSE_MIN_STEPS, (steps + COARSENING - 1) // COARSENING))


def _residual(end, r2, tof):
    """(the four misses (4, N) in km, the arrival speed (N,) that scales the time one)."""
    speed = lax.stop_gradient(jnp.sqrt(jnp.sum(end[3:6] * end[3:6], 0)))
    return jnp.concatenate([end[:3] - r2, (speed * (end[6] - tof))[None]]), speed


def _jacobian(dr, dt, speed):
    """d residual / d (v1, span) as (N, 4, 4) from those of the end's position (4, 3, N) and time (4, N)."""
    rows = jnp.concatenate([dr, (speed * dt)[:, None]], 1)  # (4 unknowns, 4 equations, N)
    return jnp.transpose(rows, (2, 1, 0))


def _solve(jac, b):
    """x (4, N) with jac x = b lane by lane, jac (N, 4, 4) and b (4, N)."""
    return jnp.linalg.solve(jac, b.T[..., None])[..., 0].T


def iterate(acceleration, mu, steps, tol_km, jacobian: bool, r1, r2, tof, lanes, budget, lazy: bool = False):
    """Newton (jacobian=True, flights in coarse(steps)) or chord steps on (v1, span) for rows r1, r2 (3, N)
    and tof (N,), in `steps` RK8 steps: a static number, or one traced count per lane (N,), with a
    backtracking line search: a flight that neither lowers the miss nor lands within NEAR_KM is not kept,
    and the step from the last point kept is halved.

    lanes = (best (4, N), step (4, N), jac (N, 4, 4), v2 (3, N), miss (N,), refresh (N,)): best is the last
    point kept (v1 and span), best + step the next to fly, v2 its arrival velocity, miss its miss, jac the
    Jacobian the step came from, refresh whether the next Newton flight takes derivatives; a lane that is not
    flying keeps them as they are. budget (N,): flights each lane may take. A lane flies until its best
    meets tol_km, it has no finite flight, it runs out of budget, or, in Newton steps, its best comes within
    NEAR_KM. Returns the lanes and the flights each took. lazy: a flight no lane takes derivatives from is
    flown without them (the same arithmetic; a branch more to compile, worth it for parts from Python)."""
    stop_km = NEAR_KM if jacobian else tol_km

    def body(c):
        (best, step, jac, v2, miss, refresh), flying, taken = c
        x = best + step
        if jacobian:  # the lanes that do not ask for derivatives keep their Jacobian
            with_d = lambda x_: flight_and_sensitivity(acceleration, mu, coarse(steps), r1, x_[:3], x_[3])
            without = lambda x_: (flight(acceleration, mu, coarse(steps), jnp.concatenate([r1, x_[:3]]), x_[3]),
                                  jnp.zeros((4, 7) + x_.shape[1:], x_.dtype))
            end, d = lax.cond(jnp.any(flying & refresh), with_d, without, x) if lazy else with_d(x)
        else:
            end = flight(acceleration, mu, steps, jnp.concatenate([r1, x[:3]]), x[3])
        res, speed = _residual(end, r2, tof)
        m = jnp.sqrt(jnp.sum(res * res, 0))
        # kept if it lowers the miss, or lands within NEAR_KM (where steps converge and rounding would decide);
        # never a non-finite flight
        better = flying & ((m < miss) | (m <= NEAR_KM))
        if jacobian:
            fresh = better & refresh
            jac = jnp.where(fresh[:, None, None], _jacobian(d[:, :3], d[:, 6], speed), jac)
            # derivatives again unless this flight lands within JAC_KM with derivatives of its own, or shrinks
            # the miss CONTRACTION-fold with older ones: near the root a Newton step is a chord step
            kept = better & (m <= JAC_KM) & (fresh | (m < CONTRACTION * miss))
            refresh = jnp.where(flying, ~kept, refresh)
        dx = -_solve(jac, res)
        # at most MAX_STEP_KM_S on v1 and half the span: far from the root a full step can overshoot wildly
        limit = jnp.minimum(MAX_STEP_KM_S / jnp.maximum(jnp.sqrt(jnp.sum(dx[:3] * dx[:3], 0)), 1e-300),
                            0.5 * jnp.abs(x[3]) / jnp.maximum(jnp.abs(dx[3]), 1e-300))
        dx = dx * jnp.minimum(1.0, limit)
        best, step = jnp.where(better, x, best), jnp.where(better, dx, jnp.where(flying, 0.5 * step, step))
        v2, miss = jnp.where(better, end[3:6], v2), jnp.where(better, m, miss)
        going = flying & (miss > tol_km) & jnp.isfinite(miss)
        taken = taken + flying
        lanes = (best, step, jac, v2, miss, refresh)
        return lanes, going & ~(better & (m <= stop_km)) & (taken < budget), taken

    lanes, _, taken = lax.while_loop(lambda c: jnp.any(c[1]), body, (lanes, budget > 0, jnp.zeros_like(budget)))
    return lanes, taken


def two_body_jacobian(mu, r1, v1, span):
    """d residual / d (v1, span) (N, 4, 4) of the two-body arc from rows r1, v1 (3, N) over the universal
    anomaly span (N,), in closed form: the first Newton step needs no flight with derivatives."""
    def end(v, chi):  # the rows (r, v, t) at the universal anomaly chi, as a flight's
        state, t = at_universal_anomaly(jnp.concatenate([r1, v]).T, chi, mu)
        return jnp.concatenate([state.T, t[None]])

    e, d = _with_derivatives(end, v1, span)
    return _jacobian(d[:, :3], d[:, 6], jnp.sqrt(jnp.sum(e[3:6] * e[3:6], 0)))


def start(mu, r1, v, span):
    """The lanes of `iterate` at the start v (3, N) and span (N,) from rows r1 (3, N), with the Jacobian of
    the two-body arc."""
    n = v.shape[1]
    x = jnp.concatenate([v, span[None]])
    return (x, jnp.zeros_like(x), two_body_jacobian(mu, r1, v, span), jnp.full_like(v, jnp.nan),
            jnp.full((n,), jnp.inf), jnp.zeros((n,), bool))


def two_body_span(mu, r1, v1, tof):
    """The span of s (N,) of the two-body arc from rows r1, v1 (3, N) over tof (N,): shooting starts there."""
    return arc_universal_anomaly(jnp.concatenate([r1, v1]).T, tof, mu)


@partial(jax.custom_jvp, nondiff_argnums=(0, 1, 2, 3, 4))
def rows_shoot(acceleration, mu, steps, tol_km, max_flights, r1, r2, tof, v_guess):
    """(v1, v2, miss, span) for rows (3, N) under the caller's trace: Newton flights on every lane until each
    is near, then chord flights, at most max_flights in all."""
    budget = jnp.full(tof.shape, max_flights - 1, jnp.int32)  # one flight kept for the chord steps
    lanes = start(mu, r1, v_guess, two_body_span(mu, r1, v_guess, tof))
    lanes, taken = iterate(acceleration, mu, steps, tol_km, True, r1, r2, tof, lanes, budget)
    near = lanes[4] <= NEAR_KM  # of the coarse flight: the chord steps judge their own flights
    lanes = (*lanes[:4], jnp.where(near, jnp.inf, lanes[4]), *lanes[5:])
    lanes, _ = iterate(acceleration, mu, steps, tol_km, False, r1, r2, tof, lanes,
                       jnp.where(near, budget + 1 - taken, 0))
    x, _, _, v2, miss, _ = lanes
    return x[:3], v2, miss, x[3]


@rows_shoot.defjvp
def _rows_shoot_jvp(acceleration, mu, steps, tol_km, max_flights, primals, tangents):
    """At the solution r(v1, span; r1) = r2 and t(v1, span; r1) = tof:
    J (dv1, dspan) = (dr2, dtof) - d(r, t)/dr1 dr1, with the RK8 stages in a loop: derivatives compile in
    a fraction of the time and cost a few flights at most."""
    r1, r2, tof, v_guess = primals
    dr1, dr2, dtof, _ = tangents
    v1, v2, miss, span = rows_shoot(acceleration, mu, steps, tol_km, max_flights, r1, r2, tof, v_guess)
    v1, span = lax.stop_gradient(v1), lax.stop_gradient(span)
    end, d = flight_and_sensitivity(acceleration, mu, steps, r1, v1, span, rk8_step)
    _, speed = _residual(end, r2, tof)
    _, de = jax.jvp(lambda r: flight(acceleration, mu, steps, jnp.concatenate([r, v1]), span, rk8_step), (r1,), (dr1,))
    b = jnp.concatenate([dr2 - de[:3], (speed * (dtof - de[6]))[None]])
    dx = _solve(_jacobian(d[:, :3], d[:, 6], speed), b)
    dv2 = de[3:6] + jnp.einsum("jin,jn->in", d[:, 3:6], dx)
    return (v1, v2, miss, span), (dx[:3], dv2, jnp.zeros_like(miss), dx[3])


@lru_cache(maxsize=None)
def _round_program():
    """`_round` compiled for calls from Python, with the CPU's widest vectors."""
    return jax.jit(_round, static_argnums=(0, 1, 3, 4), compiler_options=wide_vector_options())


def _round(acceleration, mu, steps, tol_km, jacobian, r1, r2, tof, lanes, budget):
    """`iterate` on a part given as (N, ...) arrays, in and out; steps per lane (N,), traced, so that one
    program serves every number of steps."""
    best, step, jac, v2, miss, refresh = lanes
    (best, step, jac, v2, miss, refresh), taken = iterate(acceleration, mu, steps, tol_km, jacobian, r1.T, r2.T,
                                                          tof, (best.T, step.T, jac, v2.T, miss, refresh), budget,
                                                          lazy=True)
    return (best.T, step.T, jac, v2.T, miss, refresh), taken


def shoot_from_python(acceleration, mu, steps, tol_km, max_flights, r1, r2, tof, v_guess, span, jac, live):
    """`rows_shoot` for (N, 3) NumPy arrays, lanes in `live` only, from v_guess and span (N,) with the
    two-body Jacobian there (N, 4, 4), steps (N,) RK8 steps per lane, in parts (of lanes with similar numbers
    of steps) and rounds: (v1, v2, miss)."""
    n = len(tof)
    steps = np.asarray(steps, np.int32)
    size = min(PART_LANES, fine_bucket(n))
    lanes = [np.array(a) for a in (np.concatenate([v_guess, span[:, None]], 1), np.zeros((n, 4)), jac,
                                   np.full((n, 3), np.nan), np.full(n, np.inf), np.zeros(n, bool))]
    left = np.where(live, max_flights, 0)
    phase = np.where(live, NEWTON, DONE)
    while True:
        tasks = []
        refresh = lanes[5]
        for jacobian, todo in ((True, (phase == NEWTON) & refresh), (True, (phase == NEWTON) & ~refresh),
                               (False, phase == CHORD)):
            todo = np.flatnonzero(todo & (left > 0))
            todo = todo[np.argsort(steps[todo], kind="stable")]
            if todo.size:
                padded = pad_lanes(todo, -(-todo.size // size) * size)
                tasks += [(jacobian, padded[i:i + size], min(size, todo.size - i)) for i in range(0, todo.size, size)]
        if not tasks:
            return lanes[0][:, :3], lanes[3], lanes[4]

        def run(task):
            jacobian, part, _ = task
            budget = np.minimum(left[part] - jacobian, ROUND_FLIGHTS).astype(np.int32)
            return jax.device_get(_round_program()(acceleration, mu, steps[part], tol_km, jacobian, r1[part],
                                                   r2[part], tof[part], [a[part] for a in lanes], budget))

        for (_, part, real), (out, taken) in zip(tasks, on_threads(run, tasks)):
            part = part[:real]  # the padding cut
            for a, b in zip(lanes, out):
                a[part] = b[:real]
            left[part] -= taken[:real]
        # as in `rows_shoot`: a Newton lane near its root (on its coarse flight) goes on in chord steps
        miss = lanes[4]
        phase[(phase == CHORD) & ((miss <= tol_km) | ~np.isfinite(miss))] = DONE
        newton = phase == NEWTON
        phase[newton & (~np.isfinite(miss) | (left <= 1))] = DONE
        near = newton & (miss <= NEAR_KM)
        phase[near], miss[near] = CHORD, np.inf
