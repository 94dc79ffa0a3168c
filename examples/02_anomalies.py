"""HOMA paper Fig. 8: mean, eccentric and true anomaly and flight path angle over one orbit, e = 0.7.

The paper gives only e; a = 20000 km here (the curves against time/period do not depend on a).
Run: python examples/02_anomalies.py [OUT_DIR]   (default out/02_anomalies)
"""
import sys
from pathlib import Path

import numpy as np

import homa_jax as hj
from homa_jax import plot

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/02_anomalies")
a, e = 20000.0, 0.7
T = float(hj.period(a, hj.EARTH.mu))
ts = np.linspace(0.0, T, 721)
M = 2 * np.pi * ts / T  # from periapsis
E = hj.mean_to_eccentric(M, e)
nu = hj.eccentric_to_true(E, e)
gamma = hj.flight_path_angle(nu, e)
print(f"period {T:.1f} s; max flight path angle {np.degrees(float(np.max(gamma))):.4f} deg "
      f"(theory arcsin(e) = {np.degrees(np.arcsin(e)):.4f} deg)")
plot.plot_anomalies(ts, M, E, nu, gamma, title="Anomalies over one orbit, e = 0.7", path=out / "fig8_anomalies.png")
print(f"figure written to {out}/")
