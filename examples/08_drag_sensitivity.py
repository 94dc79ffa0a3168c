"""Sensitivity of a low orbit to its ballistic coefficient: d(final state)/d(Cd A/m) by autodiff.

An ISS-like orbit (the built-in "iss" case) flies 12 hours under J2 and Harris-Priester drag. One call
of `jax.jvp` through `hj.propagate` (forward mode: one input) gives the derivative of the final state
with respect to the ballistic coefficient B = Cd A/m (traced through `params`); a batch of 32 copies, each lane with its
own B (`hj.propagate_batch(..., params=...)`), shows the along-track drift it predicts. The figure
draws the batch's drift against B with the tangent line from the derivative.
Run: python examples/08_drag_sensitivity.py [OUT_DIR]   (default out/08_drag_sensitivity)
"""
import sys
from pathlib import Path

import jax
import matplotlib.pyplot as plt
import numpy as np

import homa_jax as hj
from homa_jax.cases import get_case

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/08_drag_sensitivity")
out.mkdir(parents=True, exist_ok=True)
DURATION_S, STEP_S = 43200.0, 60.0
B0 = 0.005  # m^2/kg, e.g. Cd 2.2 with 0.0023 m^2 per kg (the ISS is about 0.004-0.007)
x0 = np.asarray(get_case("iss").state())
model = hj.ForceModel(gravity="J2", drag=hj.Drag(B0), epoch="2024-01-01T00:00:00Z", table_span_days=(-0.1, 1.0))


def final_state(b):
    return hj.propagate(x0, [0.0, DURATION_S], model, step_s=STEP_S, params={"cd_area_over_mass_m2_kg": b},
                        derivatives="forward")[-1]


# the final state and its derivative (6,) per (m^2/kg) together, in one compiled forward-mode pass
nominal, d_state = map(np.asarray, jax.jit(lambda b: jax.jvp(final_state, (b,), (1.0,)))(B0))
along = nominal[3:] / np.linalg.norm(nominal[3:])   # along-track unit vector at the end
print(f"B = {B0} m^2/kg over {DURATION_S / 3600:.0f} h: d(position)/dB = {np.linalg.norm(d_state[:3]):,.1f} km "
      f"per m^2/kg, {d_state[:3] @ along:,.1f} km along-track")

bs = np.linspace(0.0, 2 * B0, 32)
batch = hj.propagate_batch(np.repeat(x0[None], len(bs), 0), DURATION_S, model, step_s=STEP_S,
                           save_every=int(DURATION_S / STEP_S), params={"cd_area_over_mass_m2_kg": bs})
drift = (np.asarray(batch.states[:, -1, :3]) - nominal[:3]) @ along
print(f"batch of {len(bs)} coefficients: along-track drift from {drift[0]:+.2f} km (B = 0) to {drift[-1]:+.2f} km "
      f"(B = {bs[-1]:.3f}); status {sorted(set(np.asarray(batch.status).tolist()))}")

fig, ax = plt.subplots(figsize=(6.4, 4.2))
ax.plot(bs, drift, "o", ms=4, label="propagate_batch, one B per lane")
ax.plot(bs, (bs - B0) * (d_state[:3] @ along), "-", label="tangent from jax.jvp at B0")
ax.axvline(B0, color="0.7", lw=0.8)
ax.set_xlabel("ballistic coefficient Cd A/m (m$^2$/kg)")
ax.set_ylabel("along-track offset after 12 h (km)")
ax.set_title("ISS-like orbit, J2 + Harris-Priester drag")
ax.legend()
fig.tight_layout()
fig.savefig(out / "drag_sensitivity.png", dpi=120)
print(f"wrote {out / 'drag_sensitivity.png'}")
