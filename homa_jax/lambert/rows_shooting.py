"""Shooting for Lambert's problem in point mass and zonal models, the whole batch at once.

The batch is held as rows (6, N), the layout in which XLA's CPU code runs fastest, and flown in equal RK8
steps per lane (h = tof / steps). A Newton flight carries the variational equations, so that the Jacobian
d r(tof) / d v1 comes with the state; once a lane misses by less than NEAR_KM its Jacobian is as good as
the exact one, and its last steps reuse it (chord steps, flights of the state alone, a quarter of the cost).
Far from the root a full Newton step can throw the arc further off (a perigee pass in J2 turns a 24-hour,
e = 0.8 transfer by thousands of km): a flight that neither lowers the miss nor lands within NEAR_KM is
not kept, and the step from the last point kept is halved (a backtracking line search).

From Python the lanes go in parts of PART_LANES (a part's stages and sensitivities stay in a core's
caches), side by side on the cores, and after each round of at most ROUND_FLIGHTS flights the lanes still
iterating are gathered into new parts: a few slow lanes never keep the others flying. A lane's arithmetic
does not depend on its part or round. Under the caller's trace the same iteration runs on the whole batch,
and derivatives come from the implicit function theorem at the solution (`rows_shoot`).
"""
from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ..compiled import fine_bucket, on_threads, pad_lanes
from ..dynamics.forces import rows_vector_field
from ..dynamics.rk8 import rk8_step_unrolled

MAX_STEP_KM_S = 1.0  # longest Newton step on v1: far from the root a full step can overshoot wildly
NEAR_KM = 1e-2
PART_LANES, ROUND_FLIGHTS = 128, 4


def _steps(step, steps, y):
    """y after `steps` calls of step: a static number for every lane (differentiable), or a traced count
    per lane (N,), each lane left as it is once it has its own."""
    if isinstance(steps, int):
        return lax.scan(lambda y_, _: (step(y_), None), y, None, length=steps)[0]
    return lax.fori_loop(0, jnp.max(steps), lambda k, y_: jnp.where(k < steps, step(y_), y_), y)


def flight(acceleration, steps, y, h):
    """The state rows y (6, N) after `steps` RK8 steps of h (N,)."""
    field = rows_vector_field(acceleration)
    return _steps(lambda y_: rk8_step_unrolled(field, 0.0, y_, h), steps, y)


def flight_and_sensitivity(acceleration, steps, y, h):
    """(y (6, N) after the flight, d y / d v0 (3, 6, N): block j the derivative by the start's v_j)."""
    acc = lambda r: jnp.stack(acceleration(r[0], r[1], r[2]))

    def augmented(t, ys):
        d = ys[6:].reshape(3, 6, -1)
        a, da = jax.vmap(lambda dr: jax.jvp(acc, (ys[:3],), (dr,)), out_axes=(None, 0))(d[:, :3])
        return jnp.concatenate([ys[3:6], a, jnp.concatenate([d[:, 3:], da], 1).reshape(18, -1)])

    n = y.shape[1]
    d0 = jnp.zeros((3, 6, n), y.dtype).at[jnp.arange(3), jnp.arange(3) + 3].set(1.0)
    ys = _steps(lambda c: rk8_step_unrolled(augmented, 0.0, c, h), steps, jnp.concatenate([y, d0.reshape(18, n)]))
    return ys[:6], ys[6:].reshape(3, 6, n)


def _position_jacobian(d):
    """d r / d v1 as (N, 3, 3) from the sensitivity blocks (3, 6, N)."""
    return jnp.transpose(d[:, :3], (2, 1, 0))


def _solve(jac, b):
    """x (3, N) with jac x = b lane by lane, jac (N, 3, 3) and b (3, N)."""
    return jnp.linalg.solve(jac, b.T[..., None])[..., 0].T


def iterate(acceleration, steps, tol_km, jacobian: bool, r1, r2, tof, lanes, budget):
    """Newton (jacobian=True) or chord steps on v1 for rows r1, r2 (3, N) and tof (N,), in `steps` RK8
    steps: a static number, or one traced count per lane (N,), with a backtracking line search: a flight
    that neither lowers the miss nor lands within NEAR_KM is not kept, and the step from the last point
    kept is halved.

    lanes = (best (3, N), step (3, N), jac (N, 3, 3), v2 (3, N), miss (N,)): best is the last point kept,
    best + step the next to fly, v2 its arrival velocity, miss its miss, jac the Jacobian there; a lane
    that is not flying keeps them as they are. budget (N,): flights each lane may take. A lane flies until its best
    meets tol_km, it has no finite flight, it runs out of budget, or, in Newton steps, its best comes
    within NEAR_KM. Returns the lanes and the flights each took."""
    h = tof / steps
    stop_km = NEAR_KM if jacobian else tol_km

    def body(c):
        (best, step, jac, v2, miss), flying, taken = c
        v = best + step
        if jacobian:
            y, d = flight_and_sensitivity(acceleration, steps, jnp.concatenate([r1, v]), h)
        else:
            y = flight(acceleration, steps, jnp.concatenate([r1, v]), h)
        res = y[:3] - r2
        m = jnp.sqrt(jnp.sum(res * res, 0))
        # kept if it lowers the miss, or lands within NEAR_KM (where steps converge and rounding would decide);
        # never a non-finite flight
        better = flying & ((m < miss) | (m <= NEAR_KM))
        if jacobian:
            jac = jnp.where(better[:, None, None], _position_jacobian(d), jac)
        dv = -_solve(jac, res)
        dv = dv * jnp.minimum(1.0, MAX_STEP_KM_S / jnp.maximum(jnp.sqrt(jnp.sum(dv * dv, 0)), 1e-300))
        best, step = jnp.where(better, v, best), jnp.where(better, dv, jnp.where(flying, 0.5 * step, step))
        v2, miss = jnp.where(better, y[3:], v2), jnp.where(better, m, miss)
        going = flying & (miss > tol_km) & jnp.isfinite(miss)
        taken = taken + flying
        lanes = (best, step, jac, v2, miss)
        return lanes, going & ~(better & (m <= stop_km)) & (taken < budget), taken

    lanes, _, taken = lax.while_loop(lambda c: jnp.any(c[1]), body, (lanes, budget > 0, jnp.zeros_like(budget)))
    return lanes, taken


def start(v):
    """The lanes of `iterate` at the start v (3, N)."""
    n = v.shape[1]
    eye = jnp.broadcast_to(jnp.eye(3), (n, 3, 3))
    return v, jnp.zeros_like(v), eye, jnp.full_like(v, jnp.nan), jnp.full((n,), jnp.inf)


def _near(miss, tol_km):
    return (miss > tol_km) & (miss <= NEAR_KM)


@partial(jax.custom_jvp, nondiff_argnums=(0, 1, 2, 3))
def rows_shoot(acceleration, steps, tol_km, max_flights, r1, r2, tof, v_guess):
    """(v1, v2, miss) for rows (3, N) under the caller's trace: Newton flights on every lane until each is
    near, then chord flights, at most max_flights in all."""
    budget = jnp.full(tof.shape, max_flights, jnp.int32)
    lanes, taken = iterate(acceleration, steps, tol_km, True, r1, r2, tof, start(v_guess), budget)
    lanes, _ = iterate(acceleration, steps, tol_km, False, r1, r2, tof, lanes,
                       jnp.where(_near(lanes[4], tol_km), budget - taken, 0))
    v, _, _, v2, miss = lanes
    return v, v2, miss


@rows_shoot.defjvp
def _rows_shoot_jvp(acceleration, steps, tol_km, max_flights, primals, tangents):
    """At the solution r(v1; r1, tof) = r2: J dv1 = dr2 - (dr/dr1 dr1 + dr/dtof dtof)."""
    r1, r2, tof, v_guess = primals
    dr1, dr2, dtof, _ = tangents
    v1, v2, miss = rows_shoot(acceleration, steps, tol_km, max_flights, r1, r2, tof, v_guess)
    v1 = lax.stop_gradient(v1)
    _, d = flight_and_sensitivity(acceleration, steps, jnp.concatenate([r1, v1]), tof / steps)
    arrive = lambda r, t: flight(acceleration, steps, jnp.concatenate([r, v1]), t / steps)
    _, dy = jax.jvp(arrive, (r1, tof), (dr1, dtof))
    dv1 = _solve(_position_jacobian(d), dr2 - dy[:3])
    return (v1, v2, miss), (dv1, dy[3:] + jnp.einsum("jin,jn->in", d[:, 3:], dv1), jnp.zeros_like(miss))


@partial(jax.jit, static_argnums=(0, 2, 3))
def _round(acceleration, steps, tol_km, jacobian, r1, r2, tof, lanes, budget):
    """`iterate` on a part given as (N, ...) arrays, in and out; steps per lane (N,), traced, so that one
    program serves every number of steps."""
    best, step, jac, v2, miss = lanes
    (best, step, jac, v2, miss), taken = iterate(acceleration, steps, tol_km, jacobian, r1.T, r2.T, tof,
                                                 (best.T, step.T, jac, v2.T, miss), budget)
    return (best.T, step.T, jac, v2.T, miss), taken


def shoot_from_python(acceleration, steps, tol_km, max_flights, r1, r2, tof, v_guess, live):
    """`rows_shoot` for (N, 3) NumPy arrays, lanes in `live` only, steps (N,) RK8 steps per lane, in parts
    (of lanes with similar numbers of steps) and rounds: (v1, v2, miss)."""
    n = len(tof)
    steps = np.asarray(steps, np.int32)
    size = min(PART_LANES, fine_bucket(n))
    lanes = [np.array(a, float) for a in (v_guess, np.zeros((n, 3)), np.broadcast_to(np.eye(3), (n, 3, 3)),
                                          np.full((n, 3), np.nan), np.full(n, np.inf))]
    left = np.where(live, max_flights, 0)
    chord = np.zeros(n, bool)  # lanes that came near: chord steps from then on, as in `rows_shoot`
    while True:
        flown = left < max_flights
        going = live & (left > 0) & (~flown | (np.isfinite(lanes[4]) & (lanes[4] > tol_km)))
        chord |= going & _near(lanes[4], tol_km)
        tasks = []
        for jacobian in (True, False):
            todo = np.flatnonzero(going & (chord != jacobian))
            todo = todo[np.argsort(steps[todo], kind="stable")]
            if todo.size:
                padded = pad_lanes(todo, -(-todo.size // size) * size)
                tasks += [(jacobian, padded[i:i + size], min(size, todo.size - i)) for i in range(0, todo.size, size)]
        if not tasks:
            return lanes[0], lanes[3], lanes[4]

        def run(task):
            jacobian, part, _ = task
            budget = np.minimum(left[part], ROUND_FLIGHTS).astype(np.int32)
            return jax.device_get(_round(acceleration, steps[part], tol_km, jacobian, r1[part], r2[part],
                                         tof[part], [a[part] for a in lanes], budget))

        for (_, part, real), (out, taken) in zip(tasks, on_threads(run, tasks)):
            part = part[:real]  # the padding cut
            for a, b in zip(lanes, out):
                a[part] = b[:real]
            left[part] -= taken[:real]
