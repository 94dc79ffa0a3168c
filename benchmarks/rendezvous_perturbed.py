"""Benchmark: rendezvous plans that hold in a force model (issue 18's targets), in one run.

Run: python benchmarks/rendezvous_perturbed.py [--skip-lambert | --lambert-only] [--skip-full | --full-only]
1. `hj.lambert_perturbed` on 10^4 J2 arcs (LEO to GEO radii, 0.1-1 day) against scipy shooting (DOP853 at
   rtol 1e-12, scipy.optimize.root from the same two-body start) on a sample of the same arcs: solves/s,
   compile time, the largest miss of our v1 when scipy flies it at rtol 1e-13 (its own error at 1e-12 is
   a few mm on the eccentric arcs).
2. HOMA Table 1 with seed 0 in two-body and in J2 (`--dynamics j2`): total dv, the two-body plan's miss
   in J2, the J2 plan flown by scipy DOP853 (its own J2 field: mu 398600.4418, J2 1.08262668355e-3,
   Re 6378.1363 km, pole along z), the perturbed stage's compile time and run time.
3. The same in the full model (20x20, Sun, Moon, Harris-Priester drag, SRP), in a fresh process (nothing
   compiled before it): miss when verify_plan reflies it with adaptive Dopri8.
"""
import _common  # first: keeps benchmarks/sgp4.py from shadowing the sgp4 package

import subprocess
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import root

import homa_jax as hj

MU, RE, J2 = 398600.4418, 6378.1363, 1.08262668355e-3


def j2_field(t, y):
    r = np.linalg.norm(y[:3])
    z2, k = (y[2] / r) ** 2, 1.5 * J2 * (RE / r) ** 2
    return np.concatenate([y[3:], -MU * y[:3] / r**3 * np.array([1 + k * (1 - 5 * z2)] * 2 + [1 + k * (3 - 5 * z2)])])


def scipy_flight(y, dt, rtol=1e-12):
    return solve_ivp(j2_field, (0.0, dt), y, method="DOP853", rtol=rtol, atol=rtol).y[:, -1] if dt > 0 else y


def arcs(n, seed=0):
    rng = np.random.default_rng(seed)
    def orbit(a_lo, a_hi):
        return np.stack([rng.uniform(a_lo, a_hi, n), rng.uniform(0, 0.1, n), rng.uniform(0, 1.5, n),
                         *rng.uniform(0, 2 * np.pi, (3, n))], axis=1)
    r1 = np.asarray(hj.coe_to_rv(orbit(6800, 8000), MU))[:, :3]
    r2 = np.asarray(hj.coe_to_rv(orbit(7000, 42164), MU))[:, :3]
    return r1, r2, rng.uniform(8640.0, 86400.0, n)


def clear_arcs(n, seed=1):
    """n arcs of `arcs` whose two-body solutions stay 200 km above the Earth: transfers a mission could fly."""
    r1, r2, tof = arcs(8 * n, seed)
    g = np.asarray(hj.lambert(r1, r2, tof, MU)[0])
    a, e = np.asarray(hj.rv_to_coe(np.concatenate([r1, g], 1), MU))[:, :2].T
    keep = np.flatnonzero(np.nan_to_num(a * (1 - e), nan=0.0) > hj.EARTH.radius + 200.0)[:n]
    return r1[keep], r2[keep], tof[keep]


def timed(call, runs=3):
    """(the wall times of `runs` calls after a first that compiles, that first call's result, the same as
    every later one's): the machine's noise shows in the times' range."""
    out = call()
    return _common.wall_times(lambda: call()[0].block_until_ready(), runs), out


def lambert_side(n=10_000, n_scipy=10):
    model = hj.ForceModel(gravity="J2")
    r1, r2, tof = arcs(n)
    t = time.perf_counter()
    hj.lambert_perturbed(r1, r2, tof, model, steps=1024)[0].block_until_ready()  # compiles, then runs
    first_s = time.perf_counter() - t
    t = time.perf_counter()
    v1, v2, status = hj.lambert_perturbed(r1, r2, tof, model, steps=1024)
    v1.block_until_ready()
    run_s = time.perf_counter() - t
    compile_s = first_s - run_s
    ok = np.asarray(status) == 0
    v1 = np.asarray(v1)
    guess = np.asarray(hj.lambert(r1, r2, tof, MU)[0])
    # scipy on the first arcs whose two-body orbit clears the Earth by 200 km (many random arcs dive through
    # it, where no fixed step is accurate and no mission flies)
    a, e = np.asarray(hj.rv_to_coe(np.concatenate([r1, guess], 1), MU))[:, :2].T
    sample = np.flatnonzero(a * (1 - e) > hj.EARTH.radius + 200.0)[:n_scipy]
    t = time.perf_counter()
    solved = sum(bool(root(lambda v: scipy_flight(np.concatenate([r1[i], v]), tof[i])[:3] - r2[i], guess[i],
                           tol=1e-12).success) for i in sample)
    scipy_s = (time.perf_counter() - t) / n_scipy

    def worst_mm(v1):  # our v1 of the sample flown by scipy at rtol 1e-13: its largest miss at r2
        return 1e6 * max(np.linalg.norm(scipy_flight(np.concatenate([r1[i], v1[i]]), tof[i], 1e-13)[:3] - r2[i])
                         for i in sample if np.isfinite(v1[i, 0]))

    print(f"lambert_perturbed, J2, {n:,} arcs of 0.1-1 day (1024 RK8 steps each in Sundman's variable): "
          f"{n / run_s:,.0f} solves/s "
          f"({ok.sum():,} ok, {run_s:.2f} s; compilation about {compile_s:.1f} s); scipy shooting {1 / scipy_s:.2f} solves/s "
          f"on one core ({solved}/{n_scipy} converged): {scipy_s * n / run_s:,.0f}x, "
          f"{scipy_s * n / run_s / 2:,.0f}x per core; on those arcs our v1 flown by scipy misses r2 by at most "
          f"{worst_mm(v1):.2f} mm")
    # the default: each lane the fewest steps that keep its time step at the lowest point of its two-body arc
    # within a day / 1024 (the same programs)
    times, (v1, _, status) = timed(lambda: hj.lambert_perturbed(r1, r2, tof, model, step_s=86400.0 / 1024))
    per_lane_s = min(times)
    counts = np.bincount(np.asarray(status), minlength=7)
    print(f"  with each lane's own steps, at most 84.4 s at its lowest point: {n / per_lane_s:,.0f} solves/s "
          f"(best of {len(times)}; {n / max(times):,.0f} in the slowest run; {counts[0]:,} ok, {counts[1]:,} through "
          f"the Earth, {per_lane_s:.2f} s), {scipy_s * n / per_lane_s / 2:,.0f}x "
          f"scipy per core; on the same arcs flown by scipy at most {worst_mm(np.asarray(v1)):.2f} mm")
    # a lane's own miss may sit just under tol_km, and its flight's discretisation adds to it
    times, (v1, _, _) = timed(lambda: hj.lambert_perturbed(r1, r2, tof, model, step_s=86400.0 / 1024, tol_km=1e-7))
    print(f"  the same at tol_km = 1e-7: {n / min(times):,.0f} solves/s (best of {len(times)}; "
          f"{n / max(times):,.0f} in the slowest run); flown by scipy at most {worst_mm(np.asarray(v1)):.2f} mm")
    r1, r2, tof = clear_arcs(n)
    times, (_, _, status) = timed(lambda: hj.lambert_perturbed(r1, r2, tof, model, step_s=86400.0 / 1024))
    print(f"  {n:,} arcs that stay 200 km above the Earth, the same steps: {n / min(times):,.0f} solves/s "
          f"(best of {len(times)}; {n / max(times):,.0f} in the slowest run; {int(np.sum(np.asarray(status) == 0)):,} "
          f"ok, {min(times):.2f} s)")


def table1(dynamics):
    from homa_jax.optimize.scenario import load_scenario

    problem, opt = load_scenario(None, dynamics=dynamics)
    t = time.perf_counter()
    result = hj.optimize.rendezvous(problem, population=opt["population"], generations=opt["generations"], seed=0,
                                    progress=False)
    wall = time.perf_counter() - t
    line = f"{dynamics:>8s}: total dv {result.total_dv:.4f} km/s, feasible {result.feasible}, wall {wall:.0f} s"
    v = result.verification
    line += (f"; verify_plan ({v['dynamics']}): miss {v['position_error_km'] * 1e3:.3g} m, "
             f"{v['velocity_error_km_s'] * 1e6:.3g} mm/s, max impulse {v['max_impulse_km_s']:.4f} km/s, "
             f"min radius {v['min_radius_km']:.1f} km, final time {v['final_time_s']:.0f} s")
    if result.stage:
        st = result.stage
        line += (f"\n          two-body start {st['two_body_total_dv_km_s']:.4f} km/s misses by "
                 f"{st['two_body_miss_in_model_km']:.1f} km in this model; perturbed stage {st['seconds']:.1f} s after "
                 f"{st['compile_s']:.1f} s waiting for compilation (its two programs' builds, which overlap, sum to "
                 f"{st['compile_builds_s']:.1f} s; {opt['model_steps']} Adam steps on {opt['refine_top']} plans, "
                 f"{st['rk8_steps_per_plan']} RK8 steps per plan)")
    if dynamics == "j2":
        chaser, t0 = np.asarray(problem.chaser_state0), 0.0
        for t_k, dv_k in zip(result.times, result.dv):
            chaser = scipy_flight(chaser, t_k - t0)
            chaser[3:] += dv_k
            t0 = t_k
        target = scipy_flight(np.asarray(problem.target_state0), t0)
        line += (f"\n          flown by scipy DOP853 (rtol 1e-12, own J2 field): miss "
                 f"{np.linalg.norm(chaser[:3] - target[:3]) * 1e3:.3g} m, "
                 f"{np.linalg.norm(chaser[3:] - target[3:]) * 1e6:.3g} mm/s")
    print(line, flush=True)
    return result


def main():
    from _common import machine

    if "--full-only" in sys.argv:
        table1("full")
        return
    print(f"machine: {machine()}")
    if "--skip-lambert" not in sys.argv:
        lambert_side()
    if "--lambert-only" in sys.argv:
        return
    two_body = table1("two-body")
    j2 = table1("j2")
    print(f"J2 plan against the two-body optimum of the same seed: {j2.total_dv / two_body.total_dv - 1:+.2%}")
    if "--skip-full" not in sys.argv:  # in a process of its own: it compiles everything, the search included
        print("(full model in a fresh process)", flush=True)
        subprocess.run([sys.executable, __file__, "--full-only"], check=True)


if __name__ == "__main__":
    main()
