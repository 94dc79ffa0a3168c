"""HOMA Table 1 (8 impulses, multi-revolution final arcs). It shares no compiled program with the
small-problem tests: in a file of its own, pytest-xdist's per-file distribution can run it beside them."""
import numpy as np

from homa_jax.optimize import rendezvous
from homa_jax.optimize.scenario import load_scenario


def test_table1_plan_is_feasible_and_verified():
    problem, _ = load_scenario(None)
    assert problem.impulses == 8 and problem.horizon_s == 131700.0 and problem.dv_max_km_s == 1.0
    result = rendezvous(problem, population=1024, generations=120, seed=3, refine_top=16, refine_steps=300,
                        progress=False)
    v = result.verification
    assert result.feasible, v
    assert v["position_error_km"] < 1e-3 and v["velocity_error_km_s"] < 1e-6  # 1 m and 1 mm/s
    assert v["max_impulse_km_s"] <= 1.0 + 1e-9 and v["min_radius_km"] >= problem.r_min_km
    assert result.times[-1] <= 131700.0 and np.all(np.diff(result.times) > 0)
    assert 2.86 < result.total_dv < 8.0  # above the lower bound, below N impulse limits
