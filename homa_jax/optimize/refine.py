"""Gradient refinement of candidate plans with optax: projected Adam on the penalised total delta-v.

The gradient flows through Kepler propagation and the Lambert solver's implicit derivatives, for a
batch of candidates at once (vmap); after every step the candidates are clipped back into the bounds.
The number of steps is a traced value, so one compilation serves every call with the same batch size
(the memetic steps inside the search and the final refinement alike).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import optax


def refine(fitness_one, x0, lo, hi, steps, learning_rate: float = 2e-3, has_aux: bool = False, lane_args=()):
    """Refine candidates x0 (K, D) for `steps` Adam steps; returns (x, fitness) of the best point each visited.

    has_aux: fitness_one returns (fitness, aux), and the aux of each best point and the gradient there are
    returned too, (x, fitness, aux, gradient), from the same evaluations as the steps. lane_args: arrays
    (K, ...) passed to fitness_one(x, *args) lane by lane."""
    opt = optax.adam(learning_rate)
    # jitted, so that the shapes of the aux below and the loop body share one trace
    value_and_grad = jax.jit(jax.vmap(jax.value_and_grad(fitness_one, has_aux=has_aux)))

    def step(_, carry):
        x, opt_state, best_x, best_f, best_aux, best_g = carry
        value, g = value_and_grad(x, *lane_args)
        f, aux = value if has_aux else (value, None)
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        improved = f < best_f
        keep = lambda new, old: jnp.where(improved.reshape(improved.shape + (1,) * (new.ndim - 1)), new, old)
        best_x, best_f, best_aux, best_g = (jax.tree_util.tree_map(keep, new, old) for new, old in
                                            ((x, best_x), (f, best_f), (aux, best_aux), (g, best_g)))
        updates, opt_state = opt.update(g, opt_state, x)
        x = jnp.clip(optax.apply_updates(x, updates), lo, hi)
        return x, opt_state, best_x, best_f, best_aux, best_g

    # steps + 1 evaluations see x_0 .. x_steps (the last update is not used): the best point visited comes
    # out of the one compiled gradient evaluation, without separate forward copies of the fitness
    inf = jnp.full(x0.shape[:1], jnp.inf)
    aux0 = None
    if has_aux:
        shapes = jax.eval_shape(value_and_grad, x0, *lane_args)[0][1]
        aux0 = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), shapes)
    carry0 = (x0, opt.init(x0), x0, inf, aux0, jnp.zeros_like(x0))
    _, _, best_x, best_f, best_aux, best_g = jax.lax.fori_loop(0, steps + 1, step, carry0)
    return (best_x, best_f, best_aux, best_g) if has_aux else (best_x, best_f)
