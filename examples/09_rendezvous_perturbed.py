"""HOMA Table 1 in a force model: the two-body plan, what it misses by when flown in J2, and the plan
refined through the differentiable propagator so that it meets the target there.

The optimiser searches in two-body dynamics, then refines its best candidates with gradients through
fixed-step RK8 flights in the model (the final arc shot to the target by `hj.lambert_perturbed`), and
verifies the result with an adaptive Dopri8 integration. Also checks the plan with scipy's DOP853.
Run: python examples/09_rendezvous_perturbed.py [OUT_DIR] [GENERATIONS | --quick] [MODEL]   (out/09_rendezvous_j2,
300, j2). --quick: the search of example 07's quick mode (120 generations of 1,024, 16 refined; the tests run it).
"""
import sys
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

import homa_jax as hj
from homa_jax.optimize.report import figures, format_table, write_plan
from homa_jax.optimize.scenario import load_scenario

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/09_rendezvous_j2")
quick = sys.argv[2:3] == ["--quick"]
problem, opt = load_scenario(None, dynamics=sys.argv[3] if len(sys.argv) > 3 else "j2")
if quick:
    opt.update(population=1024, generations=120, refine_top=16, refine_steps=300)
elif len(sys.argv) > 2:
    opt["generations"] = int(sys.argv[2])
result = hj.optimize.rendezvous(problem, **{**opt, "seed": 0})
print(format_table(result))
print(f"two-body plan {result.stage['two_body_total_dv_km_s']:.4f} km/s misses by "
      f"{result.stage['two_body_miss_in_model_km']:.1f} km in {result.verification['dynamics']}; "
      f"refined plan {result.total_dv:.4f} km/s, feasible {result.feasible}: {result.verification}")

if problem.dynamics.gravity == "J2" and not problem.dynamics.third_bodies:  # an independent flight by scipy
    mu, re, j2 = hj.EARTH.mu, hj.EARTH.gravity_radius, hj.EARTH.zonal[0]

    def field(t, y):
        r = np.linalg.norm(y[:3])
        z2, k = (y[2] / r) ** 2, 1.5 * j2 * (re / r) ** 2
        return np.concatenate([y[3:], -mu * y[:3] / r**3 * np.array([1 + k * (1 - 5 * z2)] * 2 + [1 + k * (3 - 5 * z2)])])

    def flight(y, dt):
        return solve_ivp(field, (0.0, dt), y, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1] if dt > 0 else y

    chaser, t = np.asarray(problem.chaser_state0), 0.0
    for t_k, dv_k in zip(result.times, result.dv):
        chaser = flight(chaser, t_k - t)
        chaser[3:] += dv_k
        t = t_k
    target = flight(np.asarray(problem.target_state0), t)
    scipy_miss_m = np.linalg.norm(chaser[:3] - target[:3]) * 1e3, np.linalg.norm(chaser[3:] - target[3:]) * 1e6
    print(f"scipy DOP853 (rtol 1e-12): miss {scipy_miss_m[0]:.3g} m, {scipy_miss_m[1]:.3g} mm/s")
written = list(write_plan(result, out)) + figures(result, out)
print("wrote", ", ".join(str(w) for w in written))
