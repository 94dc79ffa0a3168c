"""HOMA paper Fig. 9: ground track of a = 28000 km, e = 0.3, i = 60, RAAN = 30, argp = 190 deg over 5 days.

Two-body motion (as the paper's figure) and, for comparison, the same orbit with J2.
Run: python examples/03_ground_track.py [OUT_DIR]   (default out/03_ground_track)
"""
import sys
from pathlib import Path

import numpy as np

import homa_jax as hj
from homa_jax import plot

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/03_ground_track")
epoch = "2024-01-01T00:00:00Z"
state0 = hj.coe_to_rv(np.array([28000.0, 0.3, np.radians(60), np.radians(30), np.radians(190), 0.0]), hj.EARTH.mu)
ts = np.linspace(0.0, 5 * 86400.0, 3001)
traj = hj.kepler(state0, ts, hj.EARTH.mu)
traj_j2 = hj.propagate(state0, ts, hj.ForceModel(gravity="J2", epoch=epoch), rtol=1e-10, atol=1e-10)
lat, lon, alt = (np.asarray(v) for v in hj.geodetic(traj, epoch, ts))
lat2, lon2, _ = (np.asarray(v) for v in hj.geodetic(traj_j2, epoch, ts))
print(f"5 days, {5 * 86400 / float(hj.period(28000.0, hj.EARTH.mu)):.2f} revolutions; "
      f"altitude {alt.min():.0f} .. {alt.max():.0f} km; latitude reaches +-{np.abs(lat).max():.2f} deg")
plot.plot_ground_track([lat, lat2], [lon, lon2], labels=["two-body", "J2"],
                       title="Ground track, 5 days (HOMA Fig. 9)", path=out / "fig9_ground_track.png")
print(f"figure written to {out}/")
