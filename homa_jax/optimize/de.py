"""Differential evolution in JAX (DE/current-to-pbest/1/bin, Zhang & Sanderson 2009, with dithered F).

An optimiser as pure functions in the optax style: `de_init(key, fitness_fn, lo, hi, size)` -> DEState and
`de_step(state, fitness_fn, lo, hi)` -> DEState; `de_run(state, ..., generations)` scans several
generations in one jitted call. The whole population is evaluated in one vmapped call of
fitness_fn((P, D)) -> (P,). Arrays may be sharded over devices along the population axis.

A generation is `de_propose` (trial vectors), the fitness of the trials, then `de_select`: a caller that
jits these three apart compiles the fitness once for both the first population (`de_sample`) and every
generation.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

P_BEST = 0.1  # mutation towards one of the best 10%
CR = 0.9
F_RANGE = (0.3, 0.9)


class DEState(NamedTuple):
    population: jax.Array  # (P, D)
    fitness: jax.Array  # (P,)
    key: jax.Array
    generation: jax.Array  # scalar int


def de_sample(key, lo, hi, size: int):
    """A uniform first population (size, D) within the bounds, and the key to go on with."""
    key, sub = jax.random.split(key)
    return lo + (hi - lo) * jax.random.uniform(sub, (size, lo.shape[0]), dtype=jnp.float64), key


def de_init(key, fitness_fn, lo, hi, size: int) -> DEState:
    pop, key = de_sample(key, lo, hi, size)
    return DEState(pop, fitness_fn(pop), key, jnp.asarray(0))


def de_propose(state: DEState, lo, hi):
    """The trial vectors (P, D) of the next generation, and the key to go on with."""
    pop, fit, key, _ = state
    size, dim = pop.shape
    key, k_best, k_r1, k_r2, k_f, k_cr, k_j = jax.random.split(key, 7)
    n_best = max(2, int(P_BEST * size))
    order = jnp.argsort(fit)
    pbest = pop[order[jax.random.randint(k_best, (size,), 0, n_best)]]
    r1 = pop[jax.random.randint(k_r1, (size,), 0, size)]
    r2 = pop[jax.random.randint(k_r2, (size,), 0, size)]
    F = jax.random.uniform(k_f, (size, 1), minval=F_RANGE[0], maxval=F_RANGE[1], dtype=jnp.float64)
    mutant = pop + F * (pbest - pop) + F * (r1 - r2)
    cross = jax.random.uniform(k_cr, (size, dim)) < CR
    cross = cross | (jnp.arange(dim)[None, :] == jax.random.randint(k_j, (size, 1), 0, dim))
    trial = jnp.where(cross, mutant, pop)
    # out of bounds: halfway between the parent and the violated bound (keeps diversity near edges)
    trial = jnp.where(trial < lo, 0.5 * (pop + lo), trial)
    return jnp.where(trial > hi, 0.5 * (pop + hi), trial), key


def de_select(state: DEState, trial, trial_fitness, key) -> DEState:
    """The next generation: each trial replaces its parent where it is at least as fit."""
    pop, fit, _, gen = state
    better = trial_fitness <= fit
    return DEState(jnp.where(better[:, None], trial, pop), jnp.where(better, trial_fitness, fit), key, gen + 1)


def de_step(state: DEState, fitness_fn, lo, hi) -> DEState:
    trial, key = de_propose(state, lo, hi)
    return de_select(state, trial, fitness_fn(trial), key)


def de_run(state: DEState, fitness_fn, lo, hi, generations: int) -> DEState:
    """`generations` DE steps in one lax.scan."""
    def body(s, _):
        return de_step(s, fitness_fn, lo, hi), None

    state, _ = jax.lax.scan(body, state, None, length=generations)
    return state
