"""Covariance of a whole population after a day, from every orbit's state transition matrix by autodiff.

512 LEO orbits fly one day under J2 (`hj.propagate_batch`, Stormer-Cowell, 72 s steps). Six tangents
through the batch, one per component of every orbit's initial state at once (the orbits are independent),
give each orbit's state transition matrix at every output, Phi(t); an initial uncertainty P0 (100 m in
position, 0.1 m/s in velocity, each axis) then maps to P(t) = Phi P0 Phi^T. A check against central
differences of the batch itself, and `jax.grad` of a scalar of the whole batch against the matrices. The
figure: the position uncertainty of a few orbits over the day, and after a day against the orbit's height.
Run: python examples/10_population_covariance.py [OUT_DIR]   (default out/10_population_covariance)
"""
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import homa_jax as hj

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/10_population_covariance")
out.mkdir(parents=True, exist_ok=True)
DAY, STEP_S, EVERY = 86400.0, 72.0, 50   # an output every hour
n = 512
rng = np.random.default_rng(1)
a = rng.uniform(6700.0, 7600.0, n)
e, i = rng.uniform(0.0, 0.01, n), rng.uniform(0.0, np.pi, n)
coe = np.stack([a, e, i, *rng.uniform(0, 2 * np.pi, (3, n))], -1)
x0 = jnp.asarray(hj.coe_to_rv(coe, hj.EARTH.mu))
model = hj.ForceModel(gravity="J2")


def states(x):
    return hj.propagate_batch(x, DAY, model, step_s=STEP_S, save_every=EVERY, scheme="stormer12").states


basis = jnp.broadcast_to(jnp.eye(6)[:, None, :], (6, n, 6))   # component k of every orbit
tangents = jax.jit(jax.vmap(lambda t: jax.jvp(states, (x0,), (t,))[1]))   # (6, n, outputs, 6)
phi = np.moveaxis(np.asarray(tangents(basis)), 0, -1)                    # (n, outputs, 6, 6)
t_h = EVERY * STEP_S * np.arange(phi.shape[1]) / 3600

# the matrices against central differences of the batch from Python (1 m and 1 mm/s steps)
steps = np.array([1e-3] * 3 + [1e-6] * 3)
fd = np.stack([(np.asarray(states(x0 + h * e_k)) - np.asarray(states(x0 - h * e_k))) / (2 * h)
               for h, e_k in zip(steps, basis)], -1)
rel = np.linalg.norm(phi[:, -1] - fd[:, -1], axis=(1, 2)) / np.linalg.norm(fd[:, -1], axis=(1, 2))
print(f"{n} orbits, one day: state transition matrices against central differences, largest relative "
      f"difference {rel.max():.1e}")

# jax.grad of one number of the whole batch is the same derivative, read the other way
w = rng.normal(size=(n, 6))
grad = np.asarray(jax.jit(jax.grad(lambda x: jnp.sum(w * states(x)[:, -1])))(x0))
print(f"jax.grad of sum(w . final states) against w . Phi: "
      f"{np.abs(grad - np.einsum('ni,nij->nj', w, phi[:, -1])).max():.1e}")

p0 = np.diag([0.1**2] * 3 + [1e-4**2] * 3)                     # km^2, (km/s)^2
p = phi @ p0 @ np.swapaxes(phi, -1, -2)
sigma_m = 1000 * np.sqrt(np.trace(p[..., :3, :3], axis1=-2, axis2=-1))   # position, m
print(f"position uncertainty after a day: {np.median(sigma_m[:, -1]):,.0f} m median, "
      f"{sigma_m[:, -1].min():,.0f}-{sigma_m[:, -1].max():,.0f} m (from {sigma_m[0, 0]:.0f} m)")

fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.2))
for i in np.argsort(a)[np.linspace(0, n - 1, 5).astype(int)]:
    left.plot(t_h, sigma_m[i], label=f"a = {a[i]:,.0f} km")
left.set_xlabel("time (h)")
left.set_ylabel("position uncertainty, 1 sigma (m)")
left.set_title("P(t) = Phi P0 Phi$^T$, five of the orbits")
left.legend(fontsize=8)
right.scatter(a - hj.EARTH.radius, sigma_m[:, -1], s=6)
right.set_xlabel("semi-major axis less the Earth's radius (km)")
right.set_ylabel("after one day (m)")
right.set_title(f"all {n} orbits (J2, stormer12 72 s)")
fig.tight_layout()
fig.savefig(out / "population_covariance.png", dpi=120)
print(f"wrote {out / 'population_covariance.png'}")
