"""HOMA paper Sec. 5.4, Figs. 16-21: osculating elements of IRIDIUM 162 over one day from SGP4.

The TLE is read in the paper's explicitly signed spelling (Table 3), propagated with SGP4, turned from
TEME to GCRF and converted to osculating classical elements (a, e, i, RAAN, argp, true anomaly). For
context, the same initial SGP4 state is also flown by the JAX core with J2 (`hj.propagate`): the gap is
what SGP4's drag, J3/J4 and mean-element theory add over a day.
Run: python examples/06_sgp4_iridium162.py [OUT_DIR]   (default out/06_sgp4_iridium162)
"""
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import homa_jax as hj
from homa_jax import plot

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/06_sgp4_iridium162")
out.mkdir(parents=True, exist_ok=True)
LINES = ("1 43482U 18047G   18177.64341180 +.00000099 +00000-0 +23569-4 0  9999",
         "2 43482 086.4507 225.5608 0002381 102.6517 257.4950 14.43275512005031")
sats = hj.sgp4.load(*LINES, name="IRIDIUM 162")
tle = sats.tles[0]
print(f"{tle.name}: catalogue {tle.satnum}, epoch {tle.epoch_iso()}, n = {tle.mean_motion_rev_day} rev/day")

minutes = np.arange(0.0, 1440.0 + 1.0, 1.0)
ts = minutes * 60.0
states = hj.sgp4.states(sats, minutes, frame="gcrf")[0]
coe = hj.sgp4.osculating_elements(sats, minutes)[0]

epoch = tle.epoch_iso()
j2 = np.asarray(hj.propagate(states[0], ts, hj.ForceModel(gravity="J2", epoch=epoch), rtol=1e-11, atol=1e-11))
coe_j2 = np.asarray(hj.rv_to_coe(j2, hj.EARTH.mu))

names = ["a (km)", "e", "i (deg)", "RAAN (deg)", "argp (deg)", "true anomaly (deg)"]
print(f"{'element':20s} {'min':>12s} {'max':>12s}   {'max |SGP4 - J2 flight|':>22s}")
for j, name in enumerate(names):
    sgp, num = (coe[:, j], coe_j2[:, j]) if j < 2 else (np.degrees(coe[:, j]), np.degrees(coe_j2[:, j]))
    diff = np.abs(sgp - num) if j < 2 else np.abs((sgp - num + 180.0) % 360.0 - 180.0)
    print(f"{name:20s} {sgp.min():12.6f} {sgp.max():12.6f}   {diff.max():22.6f}")
print(f"position gap after one day: {np.linalg.norm(states[-1, :3] - j2[-1, :3]):.1f} km")

figures = [plot.plot_element_history(ts, coe, title="IRIDIUM 162, SGP4 osculating elements (HOMA Figs. 16-21)",
                                     path=out / "figs16_21_elements.png")]
for j, name in enumerate(names):  # one figure per element, as in the paper
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(ts / 3600.0, coe[:, j] if j < 2 else np.degrees(coe[:, j]), lw=1.0)
    ax.set_xlabel("time since epoch (h)")
    ax.set_ylabel(name)
    ax.grid(alpha=0.3)
    ax.set_title(f"IRIDIUM 162 (HOMA Fig. {16 + j})")
    fig.tight_layout()
    fig.savefig(out / f"fig{16 + j}_{name.split()[0].lower()}.png", dpi=110)
    figures.append(fig)
itrf = hj.sgp4.states(sats, minutes, frame="itrf")[0]
lat, lon, _ = hj.frames.itrf_to_geodetic(itrf[:, :3])
figures.append(plot.plot_ground_track(np.degrees(np.asarray(lat)), np.degrees(np.asarray(lon)),
                                      title="IRIDIUM 162 ground track, 1 day", path=out / "ground_track.png"))
for fig in figures:
    plt.close(fig)
print(f"figures written to {out}/")
