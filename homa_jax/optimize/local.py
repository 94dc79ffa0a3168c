"""Constrained local optimisation of finished candidates: SLSQP (scipy) on the total delta-v.

The search and its Adam refinement minimise a penalised delta-v, whose kinks at the limits hold a plan
short of the nearest constrained optimum: the cheapest plans burn at the impulse limit. SLSQP treats the
limits as constraints instead: minimise the total delta-v subject to |dv| <= dv_max on the two burns of
the final Lambert arc (the free burns are inside the limit by construction) and no arc below r_min,
within the bounds of the decision vector. Values and gradients come from the optimiser's compiled
refinement program (`GRADIENT_ROWS`), so this stage compiles nothing of its own.
"""
from __future__ import annotations

import jax
import numpy as np
from scipy.optimize import minimize

from ..compiled import on_threads
from .plan import cheapest_first, within_limits

# the quantities whose gradients the refinement program returns, by row of its weights
GRADIENT_ROWS = ("fitness", "total_dv", "dv_penultimate", "dv_last", "radius_violation_1000km")
MAX_ITERATIONS = 200


def gradient_weights(lanes: int) -> np.ndarray:
    """Weights (lanes, 5) that ask the refinement program for the gradients of total delta-v, both final
    burns and the radius violation in lanes 0-3 (lanes holding the same candidate), nothing in the rest."""
    w = np.zeros((lanes, len(GRADIENT_ROWS)))
    w[np.arange(4), np.arange(1, 5)] = 1.0
    return w


def slsqp(values_and_gradients, x0, lo, hi, dv_max: float, max_iterations: int = MAX_ITERATIONS):
    """SLSQP from x0 (D,). values_and_gradients(x) -> (values (5,), gradients (4, D)) of `GRADIENT_ROWS`
    (gradients of rows 1-4). Returns (x, its values, evaluations)."""
    cache = {}

    def at(x):
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = values_and_gradients(x)
        return cache[key]

    objective = lambda x: at(x)[0][1]
    objective_gradient = lambda x: at(x)[1][0]
    # dv_max - d_penultimate, dv_max - d_last, -radius violation (in 1000 km): all >= 0
    constraints = lambda x: np.array([dv_max - at(x)[0][2], dv_max - at(x)[0][3], -at(x)[0][4]])
    constraints_jacobian = lambda x: -at(x)[1][1:]
    out = minimize(objective, np.asarray(x0, float), jac=objective_gradient, method="SLSQP",
                   bounds=list(zip(lo, hi)), options=dict(maxiter=max_iterations, ftol=1e-12),
                   constraints=[dict(type="ineq", fun=constraints, jac=constraints_jacobian)])
    x = np.clip(out.x, lo, hi)
    return x, at(x)[0], int(out.nfev + out.njev)


def polish_with_slsqp(problem, values_and_gradients, xs, plans, starts: int):
    """The `starts` cheapest of the candidates xs (K, D) (by their plans, those within every limit first),
    each replaced by its SLSQP optimum (`slsqp`) where that is cheaper and within every limit, on
    one thread per core. Returns (xs, evaluations)."""
    plans = jax.tree_util.tree_map(np.asarray, plans)
    order = cheapest_first(problem, plans)[:starts]
    lo, hi = problem.bounds()
    runs = on_threads(lambda i: slsqp(values_and_gradients, xs[i], lo, hi, problem.dv_max_km_s), order)
    xs = xs.copy()
    for i, (x, values, _) in zip(order, runs):  # values: fitness, total, final burns, radius violation / 1000 km
        over = max(0.0, values[2] - problem.dv_max_km_s) + max(0.0, values[3] - problem.dv_max_km_s)
        if values[1] < plans.total_dv[i] and within_limits(problem, over, 1000.0 * values[4]):
            xs[i] = x
    return xs, sum(n for *_, n in runs)
