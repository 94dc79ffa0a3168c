"""HOMA paper Sec. 5.1: orbit analysis of a = 14000 km, e = 0.5, i = 60, RAAN = 80, argp = 10, nu = 170 deg.

Prints the state vector and period (the paper: r = [-3592, -20371, 0] km, v = [1.4471, -0.79836, -2.7085]
km/s, T = 16486 s) and draws Figs. 4-6: the 3D orbit, position/velocity and element histories.
Run: python examples/01_orbit_analysis.py [OUT_DIR]   (default out/01_orbit_analysis)
"""
import sys
from pathlib import Path

import numpy as np

import homa_jax as hj
from homa_jax import plot
from homa_jax.analysis import describe, format_report

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/01_orbit_analysis")
coe = np.array([14000.0, 0.5, np.radians(60), np.radians(80), np.radians(10), np.radians(170)])
state0 = hj.coe_to_rv(coe, hj.EARTH.mu)
info = describe(state0, hj.EARTH)
print(format_report(info))

T = info["period_s"]
ts = np.linspace(0.0, T, 721)
traj = np.asarray(hj.kepler(state0, ts, hj.EARTH.mu))
# the same orbit integrated numerically with ode45's equivalent: two-body, so it must close on itself
num = np.asarray(hj.propagate(state0, ts, solver="ode45", rtol=1e-10, atol=1e-10))
print(f"ode45 (Dopri5) vs analytic after one period: {np.linalg.norm(num[-1, :3] - traj[-1, :3]) * 1e3:.3f} m")

plot.plot_orbit_3d(traj, hj.EARTH, labels=["Sec. 5.1 orbit"], points=traj[:1], point_labels=["t0"],
                   path=out / "fig4_orbit_3d.png")
plot.plot_state_history(ts, traj, path=out / "fig5_state_history.png")
plot.plot_element_history(ts, hj.rv_to_coe(traj, hj.EARTH.mu), path=out / "fig6_element_history.png")
print(f"figures written to {out}/")
