"""Fixed-step flights through a force model: the differentiable propagator of the optimiser.

`fly` advances one state over a given span in a static number of equal RK8 steps, so that the result is
a smooth function of the start state, the start time and the span (reverse and forward mode alike; for
models beyond zonal gravity, reverse mode recomputes each step instead of storing its stages), and
reports the smallest radius along the way (the osculating perigee where a step passes it); `fly_arcs`
flies a sequence of arcs between burns in one scan. `Ephemeris`
holds the flight of a spacecraft that does not manoeuvre (a target, a coast before the first burn) on a
grid, and `ephemeris_at` reads it at any time with one RK8 step from the grid point before it.
Functions here work on one lane (state (6,), scalar times): `jax.vmap` them for batches.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .._array import f64, norm
from .forces import ForceModel, rows_acceleration
from .kepler import arc_min_radius
from .rk8 import rk8_step


def _rk8_scan_step(model: ForceModel, lowest: bool):
    """One RK8 step of a flight, (t, y, r_low), h -> (t + h, y', r_low'), for `lax.scan`."""
    mu = model.central.mu

    def step(carry, h):
        t, y, r_low = carry
        y_new = rk8_step(model.vector_field, t, y, h)
        if lowest:
            r_low = jnp.minimum(r_low, arc_min_radius(y, h, mu, y_new))
        return t + h, y_new, r_low

    if rows_acceleration(model) is None:
        # such fields keep many intermediates per stage: reverse mode then stores only each step's carry
        # and recomputes its stages, so that memory grows with the steps, not with the field's work
        step = jax.checkpoint(step)
    return step


def fly(model: ForceModel, state, t0, duration, steps: int, lowest: bool = True):
    """(state after `duration` seconds from time t0, smallest radius along the flight), in `steps` RK8 steps;
    lowest=False skips the radius (returned as the start's), for flights that need only their end."""
    h = f64(duration) / steps
    step = _rk8_scan_step(model, lowest)
    y0 = f64(state)
    (_, y, r_low), _ = lax.scan(lambda c, _: (step(c, h), None), (f64(t0), y0, norm(y0[:3])), None, length=steps)
    return y, r_low


def fly_arcs(model: ForceModel, state, times, steps: tuple, burn):
    """Flights between burns in one scan (one copy of the field to compile): arc k leaves at times[k] with
    the burn `burn(k, state)` (inertial dv) applied to the state there, and reaches times[k + 1] in steps[k]
    RK8 steps. Returns (the state before each burn (K, 6), the burns (K, 3), the smallest radius along
    each arc (K,), the state at times[K]) for K = len(steps); each arc as `fly` would fly it."""
    arc = np.repeat(np.arange(len(steps)), steps)
    first = np.concatenate([[True], arc[1:] != arc[:-1]])
    last = np.concatenate([first[1:], [True]])
    times = f64(times)
    h = (times[1:] - times[:-1]) / np.asarray(steps, float)
    step = _rk8_scan_step(model, True)

    def body(carry, inputs):
        t, y, r_low = carry
        k, starts = inputs
        dv = burn(k, y)
        # an arc's start: the burn, its own clock and radius, as `fly` from the state after the burn
        t = jnp.where(starts, times[k], t)
        y_after = jnp.where(starts, y.at[3:].add(dv), y)
        r_low = jnp.where(starts, norm(y[:3]), r_low)
        carry = step((t, y_after, r_low), h[k])
        return carry, (y, dv, carry[2])

    y0 = f64(state)
    (_, y_end, _), (ys, dvs, lows) = lax.scan(body, (times[0], y0, norm(y0[:3])), (arc, first))
    return ys[first], dvs[first], lows[last], y_end


class Ephemeris(NamedTuple):
    step_s: jax.Array   # grid spacing
    states: jax.Array   # (K, 6) at t = 0, step_s, 2 step_s, ...


def ephemeris(model: ForceModel, state0, span_s: float, step_s: float) -> Ephemeris:
    """The flight of a state given at t = 0 over [0, span_s], on a grid of about step_s."""
    n = max(1, math.ceil(span_s / step_s))
    h = f64(span_s / n)

    def step(carry, _):
        t, y = carry
        y_new = rk8_step(model.vector_field, t, y, h)
        return (t + h, y_new), y_new

    y0 = f64(state0)
    _, ys = lax.scan(step, (f64(0.0), y0), None, length=n)
    return Ephemeris(h, jnp.concatenate([y0[None], ys]))


def ephemeris_at(model: ForceModel, eph: Ephemeris, t):
    """The state at time t (0 <= t <= span), differentiable in t."""
    i = jnp.clip(jnp.floor(lax.stop_gradient(t) / eph.step_s), 0, eph.states.shape[0] - 1).astype(jnp.int32)
    t_i = i * eph.step_s
    return rk8_step(model.vector_field, t_i, eph.states[i], t - t_i)
