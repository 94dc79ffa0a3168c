"""Benchmark: the HOMA Table 1 rendezvous, homa_jax against pykep + pygmo on the same formulation.

Run: python benchmarks/rendezvous.py [--vs-pygmo S]   or   python benchmarks/rendezvous.py --seeds N [...]
--vs-pygmo S (the default, S = 3): for seeds 0..S-1, homa_jax's default run (`homa rendezvous`'s settings;
the first seed compiles, with no persistent cache), then pygmo's SADE (pop 60) on the same decision vector
and penalised fitness written with pykep's `propagate_lagrangian` and `lambert_problem` (radius >= r_min
along every arc, as homa_jax's), in a subprocess (pykep can abort at exit): once for the wall time of
homa_jax's first run, compilation included, and homa_jax once more at pygmo's evaluation count; then pygmo
at the evaluation count of homa_jax's default run (the seeds side by side, each timed by its CPU time: 13-15
min of one core each, 29 min in all on 2 cores). Prints best / median / worst total delta-v and feasibility,
and how much sooner homa_jax reached pygmo's best, also per core (homa_jax's wall times its cores).
--seeds N [SETTING=VALUE ...]: only homa_jax's default run for seeds 0..N-1, as a table (issue 19's seed
quality), with integer [optimizer] settings changed, e.g. `--seeds 10 slsqp_every=0`.
Rough estimates for this transfer: 4.8-5.2 km/s.
"""
import _common  # noqa: F401  (first: keeps benchmarks/sgp4.py from shadowing the sgp4 package)

import json
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def pygmo_child(budget: str, amount: float, seed: int):
    """SADE (pop 60) on the same problem, fitness in NumPy with pykep, for `amount` seconds of wall time
    (budget "wall") or `amount` fitness evaluations (budget "evaluations"; its times are then the process's
    CPU time, one core's work however many processes share the cores)."""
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

    def lowest_radius(x, dt, end):
        """The lowest radius along the conic arc from state x for dt seconds to position `end`."""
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
        return rp if passes else min(rn, np.linalg.norm(end))

    def parts(x):
        """(total dv, impulse-limit excess, km below r_min on the worst arc) of the cheapest final arc."""
        tf = x[0] * problem.horizon_s
        wts = x[1 : n + 1]
        times = np.cumsum(tf * wts / wts.sum())
        u = x[n + 1 :].reshape(n - 2, 3)
        u = u / np.maximum(1.0, np.linalg.norm(u, axis=1, keepdims=True)) * vmax
        s = prop(xc0, times[0])
        total, short = 0.0, 0.0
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
            end = prop(s, dt)
            short = max(short, problem.r_min_km - lowest_radius(s, dt, end[:3]))
            s = end
        tgt = prop(xt0, times[-1])
        tof = times[-1] - times[-2]
        best, best_parts = np.inf, (np.inf, np.inf, np.inf)
        for cw in (False, True):
            lp = pk.lambert_problem(r0=s[:3], r1=tgt[:3], tof=tof, mu=mu, cw=cw, multi_revs=problem.max_revs)
            for v1, v2 in zip(lp.v0, lp.v1):
                d1, d2 = np.linalg.norm(np.asarray(v1) - s[3:]), np.linalg.norm(tgt[3:] - np.asarray(v2))
                arc_short = max(short, problem.r_min_km - lowest_radius(np.concatenate([s[:3], v1]), tof, tgt[:3]))
                excess = max(0, d1 - vmax) + max(0, d2 - vmax)
                cost = d1 + d2 + w * (excess + max(0.0, arc_short) / 1000.0)
                if cost < best:
                    best, best_parts = cost, (total + d1 + d2, excess, max(0.0, arc_short))
        return best_parts

    def fitness(x):
        total, excess, short = parts(x)
        return min(total + w * (excess + short / 1000.0), 1e3)

    class Udp:
        def fitness(self, x):
            return [fitness(np.asarray(x))]

        def get_bounds(self):
            return (lo.tolist(), hi.tolist())

    clock = time.perf_counter if budget == "wall" else time.process_time
    t0 = clock()
    pop = pg.population(pg.problem(Udp()), size=60, seed=seed)
    algo = pg.algorithm(pg.sade(gen=10, seed=seed))
    evals, history = 60, []
    while (clock() - t0 if budget == "wall" else evals) < amount:
        pop = algo.evolve(pop)
        evals += 10 * 60
        history.append((clock() - t0, float(pop.champion_f[0])))
    total, excess, short = parts(np.asarray(pop.champion_x))
    print(json.dumps({"best": float(pop.champion_f[0]), "total_dv": total, "feasible": bool(excess == 0 and short == 0),
                      "evals": evals, "seconds": clock() - t0, "history": history}))


def evaluation_rates(problem, population):
    """Plans/s of one vmapped, jitted population fitness, and value+gradient time over forward time."""
    import jax
    import jax.numpy as jnp

    from homa_jax.optimize import evaluate_plan, fitness
    from _common import best_of

    lo, hi = (np.asarray(b) for b in problem.bounds())
    x = jnp.asarray(np.random.default_rng(0).uniform(lo, hi, (population, problem.dimension)))
    f = jax.jit(lambda x: fitness(problem, x))
    g = jax.jit(jax.vmap(jax.value_and_grad(lambda xi: evaluate_plan(problem, xi).fitness)))
    jax.block_until_ready((f(x), g(x)))
    t_f, t_g = best_of(lambda: jax.block_until_ready(f(x))), best_of(lambda: jax.block_until_ready(g(x)))
    return population / t_f, t_g / t_f


def settings_for(evaluations: int) -> dict:
    """homa_jax settings (population 1024, 16 refined) whose evaluation count before the SLSQP stage is at
    most `evaluations`."""
    kw = dict(population=1024, refine_top=16, memetic_steps=20, refine_steps=200, chunk=20)
    def count(g):
        chunks = -(-g // kw["chunk"])
        return (kw["population"] * (1 + g) + chunks * (kw["memetic_steps"] + 2) * kw["refine_top"]
                + (kw["refine_steps"] + 2) * kw["refine_top"])
    g = max(1, max((g for g in range(1, 2000) if count(g) <= evaluations), default=1))
    return dict(kw, generations=g)


def run_within(problem, evaluations: int, seed: int):
    """homa_jax at `settings_for(evaluations)`, run again with fewer generations until its whole count, the
    SLSQP stage's evaluations included, is at most `evaluations`."""
    import homa_jax as hj

    kw = settings_for(evaluations)
    while True:
        result = hj.optimize.rendezvous(problem, **kw, seed=seed, progress=False)
        if result.evaluations <= evaluations or kw["generations"] == 1:
            return result
        kw["generations"] = max(1, kw["generations"] - -(-(result.evaluations - evaluations) // kw["population"]))


def reached_after(history, value):
    """Seconds until the best of a run's history [(.., best, seconds)] first reached `value`, or None."""
    return next((t for *_, best, t in history if best <= value + 1e-12), None)


def homa_reached(row, value):
    """Seconds until homa_jax's run reached `value`: its first progress report at or below it, else its whole
    wall time where only the final refinement got there, else None."""
    t = reached_after(row["homa"].history, value)
    return t if t is not None or row["homa"].total_dv > value + 1e-12 else row["wall"]


def sooner_cells(homa_s, pygmo_s) -> str:
    """Table cells: both times, pygmo's over homa_jax's, and that per core (homa_jax ran on all of them)."""
    from homa_jax.compiled import cores

    seconds = lambda t: "-" if t is None else f"{t:.1f}"
    if homa_s is None or pygmo_s is None:
        return f"{seconds(homa_s)} | {seconds(pygmo_s)} | - | -"
    return f"{homa_s:.1f} | {pygmo_s:.1f} | {pygmo_s / homa_s:.1f}x | {pygmo_s / (homa_s * cores()):.1f}x"


def vs_pygmo(n_seeds: int):
    from _common import child_json
    from homa_jax.optimize.scenario import load_scenario

    problem, opt = load_scenario(None)
    rows = [dict(seed=seed, homa=result, wall=wall) for seed, (result, wall) in enumerate(default_runs(n_seeds))]
    budget = rows[0]["wall"]  # the first run's wall time, its compilation included
    for row in rows:
        row["pygmo"] = pg = child_json(__file__, "--pygmo-child", "wall", budget, row["seed"])
        if "error" in pg:
            raise SystemExit(f"pygmo side failed: {pg['error']}")
        print(f"pygmo seed {row['seed']}: {pg['total_dv']:.4f} km/s, feasible {pg['feasible']}, {pg['evals']:,} "
              f"evaluations in {pg['seconds']:.1f} s", flush=True)
        small = run_within(problem, pg["evals"], row["seed"])
        row["homa_equal_evals"] = small
        print(f"homa_jax at {small.evaluations:,} evaluations: {small.total_dv:.4f} km/s, feasible {small.feasible}",
              flush=True)
        hist = [(b, t) for t, b in pg["history"]]
        row["pygmo_reached_s"] = reached_after(hist, pg["best"])
        row["homa_reached_s"] = homa_reached(row, pg["total_dv"]) if pg["feasible"] else None

    print(f"\n| seed | homa_jax, defaults | wall (s) | pygmo, same wall | its evaluations | homa_jax at pygmo's "
          f"evaluations | homa_jax reached pygmo's best (s) | pygmo reached it (s) | sooner | per core |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        h, pg, small = r["homa"], r["pygmo"], r["homa_equal_evals"]
        print(f"| {r['seed']} | {dv_cell(h.total_dv, h.feasible)} | {r['wall']:.1f} | "
              f"{dv_cell(pg['total_dv'], pg['feasible'])} | {pg['evals']:,} | "
              f"{dv_cell(small.total_dv, small.feasible)} ({small.evaluations:,}) | "
              f"{sooner_cells(r['homa_reached_s'], r['pygmo_reached_s'])} |")

    # pygmo at the evaluation count of homa_jax's default run: the seeds side by side, each timed by its CPU
    # time (one core's work), against homa_jax's wall on all the cores it used
    with ThreadPoolExecutor(len(rows)) as pool:
        runs = list(pool.map(lambda r: child_json(__file__, "--pygmo-child", "evaluations", r["homa"].evaluations,
                                                  r["seed"]), rows))
    print(f"\n| seed | homa_jax, defaults (its evaluations) | pygmo, same evaluations | its CPU time (s) | "
          f"homa_jax reached pygmo's best (s) | pygmo reached it (CPU s) | sooner | per core |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r, pg in zip(rows, runs):
        if "error" in pg:
            raise SystemExit(f"pygmo side failed: {pg['error']}")
        r["pygmo_long"], h = pg, r["homa"]
        homa_s = homa_reached(r, pg["total_dv"]) if pg["feasible"] else None
        pygmo_s = reached_after([(b, t) for t, b in pg["history"]], pg["best"])
        print(f"| {r['seed']} | {dv_cell(h.total_dv, h.feasible)} ({h.evaluations:,}) | "
              f"{dv_cell(pg['total_dv'], pg['feasible'])} | {pg['seconds']:.0f} | {sooner_cells(homa_s, pygmo_s)} |")
    for name, values in (("homa_jax, defaults", [r["homa"].total_dv for r in rows]),
                         ("pygmo, same wall", [r["pygmo"]["total_dv"] for r in rows]),
                         ("homa_jax, pygmo's evaluations", [r["homa_equal_evals"].total_dv for r in rows]),
                         ("pygmo, homa_jax's evaluations", [r["pygmo_long"]["total_dv"] for r in rows])):
        print(f"{name}: best {min(values):.3f}, median {np.median(values):.3f}, worst {max(values):.3f} km/s")
    rate, grad = evaluation_rates(problem, opt["population"])
    print(f"homa_jax population fitness: {rate:,.0f} plans/s in one call of {opt['population']} (one core); "
          f"value and gradient {grad:.2f}x the forward evaluation")


def dv_cell(dv, feasible) -> str:
    return f"{dv:.3f}" + ("" if feasible else " (infeasible)")


def default_runs(n_seeds: int, overrides: dict | None = None) -> list:
    """The default Table 1 run (`homa rendezvous`'s settings, with `overrides` of its [optimizer] settings) for
    seeds 0..n_seeds-1 in one process (the first compiles): [(result, wall seconds)], each printed as it ends."""
    import homa_jax as hj
    from homa_jax.optimize.scenario import load_scenario

    problem, opt = load_scenario(None)
    runs = []
    for seed in range(n_seeds):
        t = time.perf_counter()
        result = hj.optimize.rendezvous(problem, **{**opt, **(overrides or {}), "seed": seed}, progress=False)
        runs.append((result, time.perf_counter() - t))
        print(f"seed {seed}: {result.total_dv:.4f} km/s, feasible {result.feasible}, {result.seconds:.1f} s "
              f"({runs[-1][1]:.1f} s with verification)", flush=True)
    return runs


def seed_table(n_seeds: int, overrides: dict):
    """`default_runs` as a table: total delta-v and feasibility of each seed, then best / median / worst."""
    runs = default_runs(n_seeds, overrides)
    results = [result for result, _ in runs]
    dv = np.array([r.total_dv for r in results])
    print(f"\n| settings | {' | '.join(str(k) for k in range(n_seeds))} | best | median | worst |")
    print(f"|---|{'---:|' * (n_seeds + 3)}")
    label = " ".join(f"{k}={v}" for k, v in overrides.items()) or "defaults"
    print(f"| {label} | {' | '.join(dv_cell(r.total_dv, r.feasible) for r in results)} | "
          f"{dv.min():.3f} | {np.median(dv):.3f} | {dv.max():.3f} |")
    print(f"total delta-v in km/s; evaluations {results[0].evaluations:,}; wall (s) "
          f"{', '.join(f'{wall:.1f}' for _, wall in runs)}")
    print(f"burns flown (of {results[0].problem.impulses}; the others removed): "
          f"{', '.join(str(int(r.flown.sum())) for r in results)}")


def main():
    if "--pygmo-child" in sys.argv:
        i = sys.argv.index("--pygmo-child")
        pygmo_child(sys.argv[i + 1], float(sys.argv[i + 2]), int(sys.argv[i + 3]))
        return
    from _common import machine

    print(f"machine: {machine()}")
    if "--seeds" in sys.argv:
        overrides = {k: int(v) for k, v in (a.split("=") for a in sys.argv[sys.argv.index("--seeds") + 2:])}
        seed_table(int(sys.argv[sys.argv.index("--seeds") + 1]), overrides)
    else:
        vs_pygmo(int(sys.argv[sys.argv.index("--vs-pygmo") + 1]) if "--vs-pygmo" in sys.argv else 3)


if __name__ == "__main__":
    main()
