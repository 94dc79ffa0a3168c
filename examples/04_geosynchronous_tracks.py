"""HOMA paper Fig. 10: ground tracks of geosynchronous orbits over one sidereal day.

circular inclined -> figure eight; eccentric and inclined with the perigee at the highest latitude ->
teardrop; eccentric and inclined with the perigee at a node -> slanted figure eight.
Run: python examples/04_geosynchronous_tracks.py [OUT_DIR]   (default out/04_geosynchronous_tracks)
"""
import sys
from pathlib import Path

import numpy as np

import homa_jax as hj
from homa_jax import plot
from homa_jax.cases import get_case

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/04_geosynchronous_tracks")
epoch = "2024-01-01T00:00:00Z"
sidereal_day = 2 * np.pi / hj.EARTH.rotation_rate
ts = np.linspace(0.0, sidereal_day, 1441)
lats, lons, labels = [], [], []
for name in ("geo-inclined", "geo-teardrop", "geo-slanted-eight"):
    case = get_case(name)
    traj = hj.kepler(case.state(), ts, hj.EARTH.mu)
    lat, lon, _ = (np.asarray(v) for v in hj.geodetic(traj, epoch, ts))
    lats.append(lat)
    lons.append(lon)
    labels.append(case.description)
    span = np.ptp(np.unwrap(np.radians(lon)))
    print(f"{name:24s} latitude +-{np.abs(lat).max():6.2f} deg, longitude span {np.degrees(span):6.2f} deg, "
          f"closes to {abs(lon[-1] - lon[0]):.3f} deg after one sidereal day")
plot.plot_ground_track(lats, lons, labels=labels, title="Geosynchronous ground tracks (HOMA Fig. 10)",
                       path=out / "fig10_geosynchronous_tracks.png")
print(f"figure written to {out}/")
