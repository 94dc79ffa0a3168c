"""Benchmark: the HOMA Table 1 rendezvous, homa_jax against pykep + pygmo on the same formulation.

Run: python benchmarks/rendezvous.py [--pygmo-evals N]   or   python benchmarks/rendezvous.py --seeds N
--seeds N: only homa_jax's default run for seeds 0..N-1, as a table (issue 19's seed quality).
Reports homa_jax's total delta-v (feasibility verified independently), the time to reach it after
compilation (the run is made twice with the persistent compilation cache; the second is timed),
population evaluation throughput (plans/s), gradient cost over forward cost, and pygmo's SADE on the
same decision vector and fitness written with pykep's `propagate_lagrangian` and `lambert_problem`,
run in a subprocess (pykep can abort at exit) on the same evaluation budget, with the time at which it
first reaches homa_jax's result. Rough estimates for this transfer: 4.8-5.2 km/s.
"""
import _common  # noqa: F401  (first: keeps benchmarks/sgp4.py from shadowing the sgp4 package)

import json
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def pygmo_child(budget: int, target_dv: float):
    """SADE (pop 60) on the same problem, fitness in NumPy with pykep."""
    import pygmo as pg
    import pykep as pk

    sys.path.insert(0, os.path.join(HERE, ".."))
    from homa_jax.optimize.scenario import load_scenario

    problem, _ = load_scenario(None)
    mu, n, vmax, w = problem.central.mu, problem.impulses, problem.dv_max_km_s, problem.penalty_weight
    lo, hi = problem.bounds()
    xc0, xt0 = np.asarray(problem.chaser_state0), np.asarray(problem.target_state0)

    def prop(x, dt):
        r, v = pk.propagate_lagrangian(rv=[x[:3], x[3:]], tof=dt, mu=mu)
        return np.concatenate([r, v])

    def perigee(x, dt):
        r, v = x[:3], x[3:]
        rn = np.linalg.norm(r)
        energy = v @ v / 2 - mu / rn
        h = np.linalg.norm(np.cross(r, v))
        e = np.sqrt(max(0.0, 1 + 2 * energy * h * h / mu**2))
        rp = h * h / (mu * (1 + e))
        if energy < 0:
            a = -mu / (2 * energy)
            nn = np.sqrt(mu / a**3)
            E = np.arctan2(r @ v / np.sqrt(mu * a) / e, (1 - rn / a) / e)
            M = E - e * np.sin(E)
            passes = (np.mod(-M, 2 * np.pi) / nn <= dt) or dt >= 2 * np.pi / nn
        else:
            passes = r @ v < 0
        return rp, passes

    def fitness(x):
        tf = x[0] * problem.horizon_s
        wts = x[1 : n + 1]
        times = np.cumsum(tf * wts / wts.sum())
        u = x[n + 1 :].reshape(n - 2, 3)
        u = u / np.maximum(1.0, np.linalg.norm(u, axis=1, keepdims=True)) * vmax
        s = prop(xc0, times[0])
        total, pen_r = 0.0, 0.0
        for k in range(n - 2):
            r, v = s[:3], s[3:]
            ur = r / np.linalg.norm(r)
            un = np.cross(r, v)
            un /= np.linalg.norm(un)
            dv = u[k, 0] * ur + u[k, 1] * np.cross(un, ur) + u[k, 2] * un
            s = s.copy()
            s[3:] += dv
            total += np.linalg.norm(dv)
            dt = times[k + 1] - times[k]
            rp, passes = perigee(s, dt)
            if passes:
                pen_r = max(pen_r, max(0.0, problem.r_min_km - rp))
            s = prop(s, dt)
        tgt = prop(xt0, times[-1])
        tof = times[-1] - times[-2]
        best = 1e3
        for cw in (False, True):
            lp = pk.lambert_problem(r0=s[:3], r1=tgt[:3], tof=tof, mu=mu, cw=cw, multi_revs=problem.max_revs)
            for v1, v2 in zip(lp.v0, lp.v1):
                d1, d2 = np.linalg.norm(np.asarray(v1) - s[3:]), np.linalg.norm(tgt[3:] - np.asarray(v2))
                rp, passes = perigee(np.concatenate([s[:3], v1]), tof)
                pr = max(0.0, problem.r_min_km - rp) if passes else 0.0
                cost = d1 + d2 + w * (max(0, d1 - vmax) + max(0, d2 - vmax) + pr / 1000.0)
                best = min(best, cost)
        return total + best + w * pen_r / 1000.0

    class Udp:
        def fitness(self, x):
            return [fitness(np.asarray(x))]

        def get_bounds(self):
            return (lo.tolist(), hi.tolist())

    t0 = time.perf_counter()
    pop = pg.population(pg.problem(Udp()), size=60, seed=0)
    algo = pg.algorithm(pg.sade(gen=50, seed=0))
    evals, reached = 60, None
    t_eval = time.perf_counter()
    for _ in range(3):
        fitness(pop.champion_x)
    t_eval = (time.perf_counter() - t_eval) / 3
    while evals < budget:
        pop = algo.evolve(pop)
        evals += 50 * 60
        if reached is None and pop.champion_f[0] <= target_dv:
            reached = time.perf_counter() - t0
    print(json.dumps({"best": float(pop.champion_f[0]), "evals": evals, "seconds": time.perf_counter() - t0,
                      "reached_s": reached, "eval_us": t_eval * 1e6}))


def homa_side():
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_compilation_cache_dir", os.path.join(tempfile.gettempdir(), "homa_bench_cache"))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    import homa_jax as hj
    from homa_jax.optimize import evaluate_plan, fitness
    from homa_jax.optimize.scenario import load_scenario

    problem, opt = load_scenario(None)
    kw = dict(population=opt["population"], generations=opt["generations"], seed=0, refine_top=opt["refine_top"],
              refine_steps=opt["refine_steps"], progress=False)
    first = time.perf_counter()
    hj.optimize.rendezvous(problem, **kw)
    first = time.perf_counter() - first
    result = hj.optimize.rendezvous(problem, **kw)  # compiled programs now come from the cache

    lo, hi = (np.asarray(b) for b in problem.bounds())
    x = jnp.asarray(np.random.default_rng(0).uniform(lo, hi, (opt["population"], problem.dimension)))
    f = jax.jit(lambda x: fitness(problem, x))
    g = jax.jit(jax.vmap(jax.value_and_grad(lambda xi: evaluate_plan(problem, xi).fitness)))
    def best(fn, *a, k=5):
        jax.block_until_ready(fn(*a))
        ts = []
        for _ in range(k):
            t = time.perf_counter()
            jax.block_until_ready(fn(*a))
            ts.append(time.perf_counter() - t)
        return min(ts)
    t_f, t_g = best(f, x), best(g, x)
    return result, first, opt["population"] / t_f, t_g / t_f


def seed_table(n_seeds: int):
    """The default Table 1 run (`homa rendezvous`'s settings) for seeds 0..n_seeds-1 in one process: total
    delta-v, feasibility and seconds of each (the first includes compilation), then best / median / worst."""
    import homa_jax as hj
    from homa_jax.optimize.scenario import load_scenario

    problem, opt = load_scenario(None)
    rows = []
    for seed in range(n_seeds):
        result = hj.optimize.rendezvous(problem, **{**opt, "seed": seed}, progress=False)
        rows.append((seed, result.total_dv, result.feasible, result.seconds))
        print(f"seed {seed}: {result.total_dv:.4f} km/s, feasible {result.feasible}, {result.seconds:.1f} s", flush=True)
    dv = np.array([r[1] for r in rows])
    print(f"\n| seed | {' | '.join(str(r[0]) for r in rows)} | best | median | worst |")
    print(f"|---|{'---:|' * (len(rows) + 3)}")
    print(f"| total delta-v, km/s | {' | '.join(f'{r[1]:.3f}' + ('' if r[2] else ' (infeasible)') for r in rows)} | "
          f"{dv.min():.3f} | {np.median(dv):.3f} | {dv.max():.3f} |")


def main():
    if "--pygmo-child" in sys.argv:
        pygmo_child(int(sys.argv[sys.argv.index("--pygmo-child") + 1]), float(sys.argv[-1]))
        return
    from _common import child_json, machine

    print(f"machine: {machine()}")
    if "--seeds" in sys.argv:
        seed_table(int(sys.argv[sys.argv.index("--seeds") + 1]))
        return
    result, first, rate, grad_ratio = homa_side()
    budget = result.evaluations
    if "--pygmo-evals" in sys.argv:
        budget = int(sys.argv[sys.argv.index("--pygmo-evals") + 1])
    pg_out = child_json(__file__, "--pygmo-child", budget, result.total_dv)
    v = result.verification
    print(f"\nhoma_jax: total dv {result.total_dv:.4f} km/s, feasible {result.feasible} (miss {v['position_error_km']*1e3:.2g} m, "
          f"max impulse {v['max_impulse_km_s']:.6f} km/s, min radius {v['min_radius_km']:.1f} km at t = {v['min_radius_t_s']:.0f} s)")
    print(f"          {result.evaluations:,} evaluations in {result.seconds:.1f} s after compilation "
          f"(first run with compilation {first:.1f} s); rough estimates 4.8-5.2 km/s")
    print(f"          population evaluation {rate:,.0f} plans/s; value+gradient over forward {grad_ratio:.2f}x")
    if "best" in pg_out:
        reached = pg_out["reached_s"]
        print(f"pygmo SADE + pykep: best {pg_out['best']:.4f} km/s after {pg_out['evals']:,} evaluations in "
              f"{pg_out['seconds']:.1f} s ({pg_out['eval_us']:.0f} us per evaluation); "
              + (f"reached homa_jax's {result.total_dv:.4f} at {reached:.1f} s: homa_jax {reached / result.seconds:.1f}x sooner"
                 if reached is not None else
                 f"never reached {result.total_dv:.4f}: homa_jax at least {pg_out['seconds'] / result.seconds:.1f}x sooner"))
    else:
        print(f"pygmo side failed: {pg_out}")


if __name__ == "__main__":
    main()
