"""HOMA Table 1 (8 impulses, multi-revolution final arcs), solved by example 07 in its quick mode, then in J2
by example 09, whose search is example 07's (the same compiled programs). They share no compiled program
with the small-problem tests: in a file of their own, pytest-xdist's per-file distribution can run them
beside those."""
import json
import runpy
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def run_example(script, tmp_path, monkeypatch):
    script = ROOT / "examples" / script
    monkeypatch.setattr("sys.argv", [str(script), str(tmp_path), "--quick"])
    try:
        return runpy.run_path(str(script), run_name="__main__")
    finally:
        plt.close("all")


def test_example_07_solves_table1_and_writes_its_plan_and_figures(tmp_path, monkeypatch, capsys):
    ran = run_example("07_rendezvous_table1.py", tmp_path, monkeypatch)
    problem, result = ran["problem"], ran["result"]
    assert problem.impulses == 8 and problem.horizon_s == 131700.0 and problem.dv_max_km_s == 1.0
    v = result.verification
    assert result.feasible, v
    assert v["position_error_km"] < 1e-3 and v["velocity_error_km_s"] < 1e-6  # 1 m and 1 mm/s
    assert v["max_impulse_km_s"] <= 1.0 + 1e-9 and v["min_radius_km"] >= problem.r_min_km
    assert result.times[-1] <= 131700.0 and np.all(np.diff(result.times) > 0)
    assert 2.86 < result.total_dv < 8.0  # above the lower bound, below N impulse limits
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert plan["total_dv_km_s"] == result.total_dv and len(plan["impulses"]) == 8
    assert {p.name for p in tmp_path.glob("*.png")} == {"fig11_transfer_3d.png", "fig12_chaser_elements.png",
                                                       "fig13_14_states.png", "fig15_ground_track.png"}
    assert "d(total dv)/d(t_k)" in capsys.readouterr().out


def test_example_09_refines_table1_in_j2_until_scipy_meets_the_target(tmp_path, monkeypatch, capsys):
    ran = run_example("09_rendezvous_perturbed.py", tmp_path, monkeypatch)
    problem, result = ran["problem"], ran["result"]
    assert problem.impulses == 8 and problem.dynamics.gravity == "J2" and not problem.dynamics.third_bodies
    v = result.verification
    assert result.feasible and v["dynamics"] == "J2", v
    assert v["position_error_km"] < 1e-3 and v["velocity_error_km_s"] < 1e-6
    assert v["max_impulse_km_s"] <= 1.0 + 1e-9 and v["min_radius_km"] >= problem.r_min_km
    assert result.stage["two_body_miss_in_model_km"] > 10.0  # the two-body plan alone does not hold in J2
    assert 2.86 < result.total_dv < 8.0
    # flown by scipy's DOP853 in the example's own J2 field: within a metre and a millimetre per second
    miss_m, miss_mm_s = ran["scipy_miss_m"]
    assert miss_m < 1.0 and miss_mm_s < 1.0, ran["scipy_miss_m"]
    assert json.loads((tmp_path / "plan.json").read_text())["total_dv_km_s"] == result.total_dv
    assert "fig11_transfer_3d.png" in {p.name for p in tmp_path.glob("*.png")}
    assert "scipy DOP853" in capsys.readouterr().out
