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


def refine(fitness_one, x0, lo, hi, steps, learning_rate: float = 2e-3, has_aux: bool = False):
    """Refine candidates x0 (K, D) for `steps` Adam steps; returns (x, fitness) of the best point each visited.

    has_aux: fitness_one returns (fitness, aux), and the aux of each best point is returned too,
    (x, fitness, aux), from the same evaluations as the gradients."""
    opt = optax.adam(learning_rate)
    value_and_grad = jax.vmap(jax.value_and_grad(fitness_one, has_aux=has_aux))

    def step(_, carry):
        x, opt_state, best_x, best_f, best_aux = carry
        value, g = value_and_grad(x)
        f, aux = value if has_aux else (value, None)
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        improved = f < best_f
        best_x = jnp.where(improved[:, None], x, best_x)
        best_f = jnp.where(improved, f, best_f)
        keep = lambda new, old: jnp.where(improved.reshape(improved.shape + (1,) * (new.ndim - 1)), new, old)
        best_aux = jax.tree_util.tree_map(keep, aux, best_aux)
        updates, opt_state = opt.update(g, opt_state, x)
        x = jnp.clip(optax.apply_updates(x, updates), lo, hi)
        return x, opt_state, best_x, best_f, best_aux

    # steps + 1 evaluations see x_0 .. x_steps (the last update is not used): the best point visited comes
    # out of the one compiled gradient evaluation, without separate forward copies of the fitness
    inf = jnp.full(x0.shape[:1], jnp.inf)
    aux0 = None
    if has_aux:
        shapes = jax.eval_shape(lambda x: jax.vmap(fitness_one)(x)[1], x0)
        aux0 = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), shapes)
    _, _, best_x, best_f, best_aux = jax.lax.fori_loop(0, steps + 1, step, (x0, opt.init(x0), x0, inf, aux0))
    return (best_x, best_f, best_aux) if has_aux else (best_x, best_f)
