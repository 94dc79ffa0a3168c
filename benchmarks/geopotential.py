"""Benchmark: the geopotential acceleration, compile time and run time, against `jax.grad` of the potential.

Run: python benchmarks/geopotential.py
EIGEN-6S truncated to (4, 4), (20, 20) and (70, 70), at 1 and 1,024 random body-fixed points 6,600-8,000
km from the centre. Each function is jitted on its own and compiled once (the compilation's wall
time is shown). The run time is the best of 5 timed loops of at least 0.2 s. It compares
`geopotential.acceleration` (closed form, one scan over degree) with `jax.grad` of
`geopotential.potential` (autodiff through the potential's recursion). It also shows the largest
difference between the two.
"""
import _common  # noqa: F401  (first: keeps benchmarks/sgp4.py from shadowing the sgp4 package)

import time

import jax
import jax.numpy as jnp
import numpy as np

from homa_jax.dynamics import geopotential as gp

FIELDS = ((4, 4), (20, 20), (70, 70))
SIZES = (1, 1024)


def points(n, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    return jnp.asarray(d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(6600.0, 8000.0, (n, 1)))


def compile_and_time(fn, x):
    t = time.perf_counter()
    compiled = jax.jit(fn).lower(x).compile()
    compile_s = time.perf_counter() - t
    out = jax.block_until_ready(compiled(x))
    best = float("inf")
    for _ in range(5):
        k, t = 0, time.perf_counter()
        while k == 0 or time.perf_counter() - t < 0.2:
            jax.block_until_ready(compiled(x))
            k += 1
        best = min(best, (time.perf_counter() - t) / k)
    return compile_s, best, np.asarray(out)


def main():
    print(f"machine: {_common.machine()}")
    print("| field | points | closed form: compile (s) | run (us) | grad of potential: compile (s) | run (us) "
          "| closed form / grad, run | max difference (km/s^2) |\n|---|---:|---:|---:|---:|---:|---:|---:|")
    for degree, order in FIELDS:
        field = gp.eigen6s(degree, order)
        for n in SIZES:
            x = points(n)
            c1, t1, a = compile_and_time(lambda r: gp.acceleration(r, field), x)
            c2, t2, g = compile_and_time(jax.grad(lambda r: jnp.sum(gp.potential(r, field))), x)
            print(f"| ({degree}, {order}) | {n} | {c1:.2f} | {1e6 * t1:,.0f} | {c2:.2f} | {1e6 * t2:,.0f} | "
                  f"{t1 / t2:.2f} | {np.abs(a - g).max():.1e} |", flush=True)


if __name__ == "__main__":
    main()
