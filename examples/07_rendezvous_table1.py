"""HOMA paper Sec. 5.3, Table 1: an 8-impulse rendezvous from a 7000 km, 60 deg LEO to an equatorial
a = 30000 km, e = 0.1 orbit, impulse limit 1 km/s, final time <= 131,700 s; from Python.

Prints the paper's Table 2 for this solution, verifies it independently (apply the burns, coast with
`hj.kepler`), shows d(total dv)/d(impulse times), and writes plan.json / plan.csv and Figs. 11-15.
Run: python examples/07_rendezvous_table1.py [OUT_DIR] [GENERATIONS | --quick]   (default out/07_rendezvous, 300)
--quick: 120 generations of 1,024 candidates, 16 refined (the tests use it).
"""
import sys
from pathlib import Path

import numpy as np

import homa_jax as hj
from homa_jax.optimize.report import figures, format_table, write_plan
from homa_jax.optimize.scenario import load_scenario

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/07_rendezvous")
quick = sys.argv[2:3] == ["--quick"]
problem, opt = load_scenario(None)  # the built-in Table 1 case
if quick:
    opt.update(population=1024, generations=120, refine_top=16, refine_steps=300)
elif len(sys.argv) > 2:
    opt["generations"] = int(sys.argv[2])
result = hj.optimize.rendezvous(problem, population=opt["population"], generations=opt["generations"], seed=0,
                                refine_top=opt["refine_top"], refine_steps=opt["refine_steps"],
                                memetic_steps=opt["memetic_steps"])
print(format_table(result))
print(f"feasible: {result.feasible}; verification: {result.verification}")
print(f"rough estimates for this transfer (Hohmann/bi-elliptic with plane change): 4.8-5.2 km/s; "
      f"this plan: {result.total_dv:.3f} km/s")

free = np.asarray(problem.free_impulses_rtn(result.x))
grad = hj.optimize.grad_total_dv_wrt_times(problem, result.times, free)
print("d(total dv)/d(t_k), (m/s) per s:", np.array2string(np.asarray(grad) * 1e3, precision=4))
written = list(write_plan(result, out)) + figures(result, out)
print("wrote", ", ".join(str(w) for w in written))
