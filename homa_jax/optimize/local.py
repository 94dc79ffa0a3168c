"""Constrained local optimisation of candidates: SLSQP (scipy) on the total delta-v, for the elite during
the search (every few chunks) and for the refined candidates at its end, and the removal of small burns.

The search and its Adam refinement minimise a penalised delta-v, whose kinks at the limits hold a plan
short of the nearest constrained optimum: the cheapest plans burn at the impulse limit. SLSQP treats the
limits as constraints instead: minimise the total delta-v subject to |dv| <= dv_max on the two burns of
the final Lambert arc (the free burns are inside the limit by construction) and no arc below r_min,
within the bounds of the decision vector. Values and gradients come from the optimiser's compiled
refinement program (`GRADIENT_ROWS`), so this stage compiles nothing of its own. Several starts run in
lock step (`slsqp_lockstep`), so that one call of that program serves all of them.

A plan may need fewer burns than it has: SLSQP, a method for smooth problems, stops next to the kink of
|dv| at zero and leaves tiny burns. `without_small_burns` removes the free burns below 1 m/s (pins them
at zero) and optimises the rest again; the optimiser keeps that plan where it costs no more, and a
removed burn is said so in every output (`RendezvousResult.flown`) and is no maneuver in the OPM.
"""
from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import jax
import numpy as np
from scipy.optimize import minimize

from ..compiled import cores, on_threads
from .plan import cheapest_first, within_limits

# the quantities whose gradients the refinement program returns, by row of its weights
GRADIENT_ROWS = ("fitness", "total_dv", "dv_penultimate", "dv_last", "radius_violation_1000km")
MAX_ITERATIONS = 200
SEARCH_ITERATIONS = 50  # the elite's polish during the search: near its optimum is near enough there
SMALL_BURN_KM_S = 1e-3  # free burns below 1 m/s are tried without (`without_small_burns`)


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


class _Lockstep:
    """Gathers the points asked for by several SLSQP runs (one thread each) into one batched evaluation
    of all of them, once every run still going has asked (a finished run's row holds its last point), so
    that the batches, and so the results, do not depend on the threads' timing."""

    def __init__(self, evaluate, x0s):
        self.evaluate, self.points = evaluate, np.array(x0s, float)
        self.going, self.asked, self.answers, self.failed = set(range(len(x0s))), set(), {}, None
        self.cond = threading.Condition()

    def ask(self, run: int, x):
        with self.cond:
            self.points[run] = x
            self.asked.add(run)
            self._maybe_evaluate()
            self.cond.wait_for(lambda: run in self.answers or self.failed is not None)
            if self.failed is not None:
                raise RuntimeError("the lock-step evaluation failed") from self.failed
            return self.answers.pop(run)

    def finished(self, run: int):
        with self.cond:
            self.going.discard(run)
            self._maybe_evaluate()

    def _maybe_evaluate(self):
        if not self.asked or self.asked != self.going:
            return
        try:
            values, gradients = self.evaluate(self.points.copy())
            self.answers.update({r: (values[r], gradients[r]) for r in self.asked})
        except Exception as exc:  # every waiting run raises, none waits for ever
            self.failed = exc
        self.asked.clear()
        self.cond.notify_all()


def slsqp_lockstep(values_and_gradients, x0s, lo, hi, dv_max: float, max_iterations: int = MAX_ITERATIONS):
    """`slsqp` from each row of x0s (K, D), the K runs in lock step, one thread each:
    values_and_gradients(xs (K, D)) -> (values (K, 5), gradients (K, 4, D)) evaluates a point of every run in
    one call. Returns [(x, values, evaluations)] by start."""
    batch = _Lockstep(values_and_gradients, x0s)

    def run(k):
        try:
            return slsqp(lambda x: batch.ask(k, x), x0s[k], lo, hi, dv_max, max_iterations)
        finally:
            batch.finished(k)

    with ThreadPoolExecutor(len(x0s)) as pool:  # its own threads: the runs wait on each other
        return list(pool.map(run, range(len(x0s))))


def polish_with_slsqp(problem, values_and_gradients, xs, plans, starts: int, max_iterations: int = MAX_ITERATIONS):
    """The `starts` cheapest of the candidates xs (K, D) (by their plans, those within every limit first),
    each replaced by its SLSQP optimum where that is cheaper and within every limit: the starts in lock
    step (`slsqp_lockstep`), in one group per core. Returns (xs, evaluations)."""
    plans = jax.tree_util.tree_map(np.asarray, plans)
    order = cheapest_first(problem, plans)[:starts]
    lo, hi = problem.bounds()
    groups = [order[g::cores()] for g in range(min(cores(), len(order)))]
    runs = on_threads(lambda group: slsqp_lockstep(values_and_gradients, xs[group], lo, hi, problem.dv_max_km_s,
                                                   max_iterations), groups)
    xs = xs.copy()
    for group, group_runs in zip(groups, runs):
        for i, (x, values, _) in zip(group, group_runs):  # values: fitness, total, final burns, radius violation / 1000 km
            over = max(0.0, values[2] - problem.dv_max_km_s) + max(0.0, values[3] - problem.dv_max_km_s)
            if values[1] < plans.total_dv[i] and within_limits(problem, over, 1000.0 * values[4]):
                xs[i] = x
    return xs, sum(n for group_runs in runs for *_, n in group_runs)


def without_small_burns(problem, values_and_gradients, x, dv_norm, max_iterations: int = MAX_ITERATIONS):
    """The candidate x (D,), whose burns have magnitudes dv_norm (N,), with its free burns below
    SMALL_BURN_KM_S removed (set to zero and pinned there) and the rest optimised again by SLSQP; returns
    (x, values, evaluations), or None where no free burn is that small.

    |dv| has a kink at zero, where SLSQP, a method for smooth problems, stops next to it: a plan that needs
    fewer burns keeps tiny ones, and pinning them at zero often costs less delta-v, not more. Whether
    the plan without them is kept is the caller's choice (`rendezvous` keeps it where it costs no more)."""
    small = [k for k in range(problem.impulses - 2) if dv_norm[k] < SMALL_BURN_KM_S]
    if not small:
        return None
    x0 = np.array(x, float)
    for k in small:
        x0[problem.free_burn_columns(k)] = 0.0
    lo, hi = problem.bounds_keeping_removed(x0)
    one = lambda z: tuple(a[0] for a in values_and_gradients(z[None]))
    return slsqp(one, x0, lo, hi, problem.dv_max_km_s, max_iterations)
