"""The HOMA paper's future work: accuracy against computation time of the propagators, on one orbit.

IRIDIUM 162 (the paper's TLE) for one day. The reference is the full high-precision model (EIGEN-6S
20x20 in the precise ITRF, Sun and Moon from DE421, Harris-Priester drag, SRP with shadow) integrated
with Dopri8 at a tight tolerance, from SGP4's state at the TLE epoch (GCRF). Against it: two-body
(`hj.kepler`), J2, 20x20 gravity alone, the full model at an everyday tolerance, and SGP4 itself.
The spacecraft is taken as 700 kg with 4 m^2 (Cd 2.2, Cr 1.3): an assumption, the TLE does not say.
Run: python examples/05_compare_propagators.py [OUT_DIR]   (default out/05_compare_propagators)
"""
import sys
import time
from pathlib import Path

import jax
import matplotlib.pyplot as plt
import numpy as np

import homa_jax as hj
from homa_jax.cases import get_case

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/05_compare_propagators")
out.mkdir(parents=True, exist_ok=True)
sats = hj.sgp4.load(*get_case("iridium-162").tle, name="IRIDIUM 162")
epoch = sats.tles[0].epoch_iso()
ts = np.linspace(0.0, 86400.0, 289)
x0 = hj.sgp4.states(sats, 0.0, frame="gcrf")[0, 0]
area_over_mass = 4.0 / 700.0
full = dict(gravity=(20, 20), third_bodies=("sun", "moon"), drag=hj.Drag(2.2 * area_over_mass),
            srp=hj.SolarRadiationPressure(1.3 * area_over_mass), epoch=epoch, table_span_days=(-0.1, 1.1))


def timed(fn):
    jax.block_until_ready(fn())  # compile first; time the second call
    t = time.perf_counter()
    result = np.asarray(jax.block_until_ready(fn()))
    return result, time.perf_counter() - t


reference, _ = timed(lambda: hj.propagate(x0, ts, hj.ForceModel(**full), rtol=1e-13, atol=1e-13))
cases = {
    "two-body (kepler)": lambda: hj.kepler(x0, ts, hj.EARTH.mu),
    "J2 (Dopri8, 1e-10)": lambda: hj.propagate(x0, ts, hj.ForceModel(gravity="J2", epoch=epoch), rtol=1e-10,
                                                atol=1e-10),
    "20x20 (Dopri8, 1e-10)": lambda: hj.propagate(x0, ts, hj.ForceModel(gravity=(20, 20), epoch=epoch,
                                                                        table_span_days=(-0.1, 1.1)),
                                                   rtol=1e-10, atol=1e-10),
    "full model (Dopri8, 1e-10)": lambda: hj.propagate(x0, ts, hj.ForceModel(**full), rtol=1e-10, atol=1e-10),
    "SGP4": lambda: hj.sgp4.states(sats, ts / 60.0, frame="gcrf")[0],
}
print(f"IRIDIUM 162 from {epoch}, one day; reference: full model at tolerance 1e-13")
print(f"{'propagator':28s} {'time (ms)':>10s} {'max position error':>20s} {'after one day':>15s}")
fig, ax = plt.subplots(figsize=(8, 4.5))
summary = []
for label, fn in cases.items():
    traj, seconds = timed(fn)
    err_km = np.linalg.norm(traj[:, :3] - reference[:, :3], axis=-1)
    summary.append((label, seconds, err_km.max()))
    print(f"{label:28s} {seconds * 1e3:10.1f} {err_km.max() * 1e3:18.2f} m {err_km[-1] * 1e3:13.2f} m")
    ax.semilogy(ts / 3600.0, np.maximum(err_km * 1e3, 1e-4), label=label)
ax.set_xlabel("time since the TLE epoch (h)")
ax.set_ylabel("position difference from the full model (m)")
ax.grid(alpha=0.3, which="both")
ax.legend(fontsize=8)
ax.set_title("IRIDIUM 162: propagators against the full model")
fig.tight_layout()
fig.savefig(out / "accuracy_vs_time.png", dpi=110)
fig2, ax2 = plt.subplots(figsize=(6, 4))
for label, seconds, err in summary:
    ax2.loglog(seconds * 1e3, max(err * 1e3, 1e-4), "o", label=label)  # a legend: nearby points' labels overlap
ax2.legend(fontsize=7)
ax2.set_title("IRIDIUM 162: accuracy against cost, one day")
ax2.set_xlabel("computation time (ms)")
ax2.set_ylabel("max position error over one day (m)")
ax2.grid(alpha=0.3, which="both")
fig2.tight_layout()
fig2.savefig(out / "accuracy_vs_cost.png", dpi=110)
plt.close("all")
print(f"figures written to {out}/")
