"""Benchmark: `hj.kepler` (jitted, batched) against a plain NumPy loop and pykep's `propagate_lagrangian`.

Run: python benchmarks/kepler.py [N]   (default N = 1,000,000 states). Prints throughput and ratios
measured in the same run. pykep 3.0.1 needs the import fix in BENCHMARKS.md.
"""
from _common import best_of, child_json, machine  # first: it keeps benchmarks/sgp4.py from shadowing the sgp4 package

import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

import homa_jax as hj  # noqa: E402

MU = hj.EARTH.mu


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.uniform(6700.0, 45000.0, n)
    e = rng.uniform(0.0, 0.8, n)
    e = np.minimum(e, 1 - 6600.0 / a)  # keep the perigee above the Earth
    coe = np.stack([a, e, rng.uniform(0, np.pi, n), *rng.uniform(0, 2 * np.pi, (3, n))], -1)
    return np.asarray(hj.coe_to_rv(coe, MU)), rng.uniform(-86400.0, 86400.0, n)


def numpy_kepler_one(x, dt, mu=MU):
    """The same universal-variable algorithm (Vallado Algorithm 8, Newton) in plain NumPy, one state."""
    r0v, v0v = x[:3], x[3:]
    r0 = np.linalg.norm(r0v)
    alpha = 2 / r0 - v0v @ v0v / mu
    sm = np.sqrt(mu)
    sigma = r0v @ v0v / sm
    chi = sm * dt * alpha
    for _ in range(50):
        z = alpha * chi * chi
        s = np.sqrt(abs(z))
        c = (1 - np.cos(s)) / z if z > 1e-6 else ((np.cosh(s) - 1) / -z if z < -1e-6 else 0.5 - z / 24)
        S = (s - np.sin(s)) / s**3 if z > 1e-6 else ((np.sinh(s) - s) / s**3 if z < -1e-6 else 1 / 6 - z / 120)
        F = sigma * chi * chi * c + (1 - alpha * r0) * chi**3 * S + r0 * chi - sm * dt
        r = sigma * chi * (1 - z * S) + (1 - alpha * r0) * chi * chi * c + r0
        step = F / r
        chi -= step
        if abs(step) < 1e-12 * (1 + abs(chi)):
            break
    f, g = 1 - chi * chi / r0 * c, dt - chi**3 * S / sm
    rv = f * r0v + g * v0v
    rn = np.linalg.norm(rv)
    return np.concatenate([rv, sm / (rn * r0) * chi * (z * S - 1) * r0v + (1 - chi * chi / rn * c) * v0v])


def main(n=1_000_000):
    print(f"machine: {machine()}")
    x, dt = random_states(n)
    f = jax.jit(hj.kepler)
    t = time.perf_counter()
    f(x, dt, MU).block_until_ready()
    first = time.perf_counter() - t
    t_hj = best_of(lambda: f(x, dt, MU).block_until_ready(), 3)
    rate_hj = n / t_hj
    print(f"homa_jax kepler compilation (first call less the best): {first - t_hj:.2f} s")
    m = 2000
    t_np = best_of(lambda: [numpy_kepler_one(x[i], dt[i]) for i in range(m)], 2) / m
    rows = [("homa_jax kepler (jit, batch)", rate_hj, 1.0), ("NumPy loop, same algorithm", 1 / t_np, rate_hj * t_np)]
    out = child_json(__file__, "--pykep-child", n, m)  # pykep in its own process: see `child_json`
    if "error" not in out:
        t_pk = out["seconds_per_call"]
        rows.append(("pykep propagate_lagrangian loop", 1 / t_pk, rate_hj * t_pk))
        mine = np.asarray(f(x[:200], dt[:200], MU))[:, :3]
        err = np.max(np.linalg.norm(np.asarray(out["first_positions"]) - mine, axis=-1))
        print(f"max position difference vs pykep over 200 states: {err * 1e6:.3f} mm")
    else:  # pykep is an optional peer
        print(f"pykep unavailable: {out['error'][-300:]}")
    print(f"\n{'method':36s} {'propagations/s':>16s} {'homa_jax speed-up':>18s}")
    for name, rate, ratio in rows:
        print(f"{name:36s} {rate:16,.0f} {ratio:17.1f}x")


def pykep_child(n, m):
    import pykep as pk

    x, dt = random_states(n)  # the parent's states (same n, same seed)

    def pk_loop():
        for i in range(m):
            pk.propagate_lagrangian(rv=[x[i, :3], x[i, 3:]], tof=dt[i], mu=MU)

    first = [list(pk.propagate_lagrangian(rv=[x[i, :3], x[i, 3:]], tof=dt[i], mu=MU)[0]) for i in range(200)]
    print(json.dumps({"seconds_per_call": best_of(pk_loop, 2) / m, "first_positions": first}), flush=True)


if __name__ == "__main__":
    if "--pykep-child" in sys.argv:
        pykep_child(*(int(a) for a in sys.argv[sys.argv.index("--pykep-child") + 1:][:2]))
    else:
        main(int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000)
