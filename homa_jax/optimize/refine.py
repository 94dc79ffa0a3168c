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


def refine(fitness_one, x0, lo, hi, steps, learning_rate: float = 2e-3):
    """Refine candidates x0 (K, D) for `steps` Adam steps; returns (x, fitness) of the best point each visited."""
    opt = optax.adam(learning_rate)
    value_and_grad = jax.vmap(jax.value_and_grad(fitness_one))

    def step(_, carry):
        x, opt_state, best_x, best_f = carry
        f, g = value_and_grad(x)
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        improved = f < best_f
        best_x = jnp.where(improved[:, None], x, best_x)
        best_f = jnp.where(improved, f, best_f)
        updates, opt_state = opt.update(g, opt_state, x)
        x = jnp.clip(optax.apply_updates(x, updates), lo, hi)
        return x, opt_state, best_x, best_f

    # steps + 1 evaluations see x_0 .. x_steps (the last update is not used): the best point visited comes
    # out of the one compiled gradient evaluation, without separate forward copies of the fitness
    inf = jnp.full(x0.shape[:1], jnp.inf)
    _, _, best_x, best_f = jax.lax.fori_loop(0, steps + 1, step, (x0, opt.init(x0), x0, inf))
    return best_x, best_f
