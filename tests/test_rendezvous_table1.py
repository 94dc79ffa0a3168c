"""HOMA Table 1 (8 impulses, multi-revolution final arcs), solved by example 07 in its quick mode. It shares
no compiled program with the small-problem tests: in a file of its own, pytest-xdist's per-file
distribution can run it beside them."""
import json
import runpy
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def test_example_07_solves_table1_and_writes_its_plan_and_figures(tmp_path, monkeypatch, capsys):
    script = ROOT / "examples" / "07_rendezvous_table1.py"
    monkeypatch.setattr("sys.argv", [str(script), str(tmp_path), "--quick"])
    try:
        ran = runpy.run_path(str(script), run_name="__main__")
    finally:
        plt.close("all")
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
