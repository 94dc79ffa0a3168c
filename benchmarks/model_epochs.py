"""Benchmark: what a new epoch costs with the full force model, compilations and time.

Run: python benchmarks/model_epochs.py
The same force model (20x20 EIGEN-6S in the precise ITRF, Sun and Moon from DE421, Harris-Priester drag,
SRP) at three epochs, each used by `hj.propagate` (one LEO, one day, adaptive Dopri8 at 1e-10) and by
`hj.propagate_batch` (64 orbits, one day, RK8 at 60 s steps) and by `rendezvous` (a small LEO transfer,
3 impulses in 30,000 s, optimised in the model: a short two-body search, then the perturbed stage): the
XLA compilations each epoch's first call triggers, that call's wall time (compilation included) and a
second call's. The tables a model carries (gravity coefficients at its epoch, Earth rotation,
ephemerides) are arrays passed into the compiled programs, so a new epoch should compile nothing.
"""
import _common  # noqa: F401  (first: keeps benchmarks/sgp4.py from shadowing the sgp4 package)

import json
import logging
import time

import jax
import numpy as np

import homa_jax as hj
from homa_jax.cases import get_case
from homa_jax.optimize import RendezvousProblem, rendezvous

EPOCHS = ("2024-03-01T00:00:00Z", "2024-06-01T00:00:00Z", "2025-01-15T12:00:00Z")
SEARCH = dict(generations=40, seed=1, population=64, refine_top=4, memetic_steps=20, chunk=5, refine_steps=300,
              model_steps=40, progress=False)


class _Count(logging.Handler):
    n = 0

    def emit(self, record):
        if record.getMessage().startswith("Finished XLA compilation"):
            _Count.n += 1


def timed(fn):
    before, t = _Count.n, time.perf_counter()
    jax.block_until_ready(fn())
    return time.perf_counter() - t, _Count.n - before


def main():
    jax.config.update("jax_log_compiles", True)
    logging.getLogger("jax").addHandler(_Count())
    logging.getLogger("jax").setLevel(logging.WARNING)
    logging.getLogger("jax").propagate = False  # counted, not printed
    x0 = np.asarray(hj.coe_to_rv(np.array([6878.0, 0.001, *np.radians([51.6, 30.0, 40.0, 0.0])]), hj.EARTH.mu))
    pop = x0 * (1 + 1e-4 * np.random.default_rng(0).normal(size=(64, 6)))
    ts = np.linspace(0.0, 86400.0, 25)
    target = hj.coe_to_rv(np.array([7400.0, 0.01, *np.radians([52.0, 2.0, 0.0, 40.0])]), hj.EARTH.mu)
    rows = []
    for epoch in EPOCHS:
        model = hj.ForceModel(gravity=(20, 20), third_bodies=("sun", "moon"), drag=hj.Drag(0.01),
                              srp=hj.SolarRadiationPressure(0.01), epoch=epoch, table_span_days=(-1.0, 2.0))
        for name, fn in (("propagate", lambda: hj.propagate(x0, ts, model, rtol=1e-10, atol=1e-10)),
                         ("propagate_batch", lambda: hj.propagate_batch(pop, 86400.0, model, step_s=60.0).states),
                         ("rendezvous", lambda: rendezvous(RendezvousProblem(
                             get_case("iss").state(), target, impulses=3, horizon_s=30000.0, dv_max_km_s=1.0,
                             max_revs=0, epoch=epoch, dynamics=model), **SEARCH).dv)):
            first, compiles = timed(fn)
            second, _ = timed(fn)
            rows.append({"epoch": epoch, "call": name, "compilations": compiles, "first_s": round(first, 2),
                         "second_s": round(second, 3)})
            print(json.dumps(rows[-1]), flush=True)
    print(f"\nmachine: {_common.machine()}")
    print("| epoch | call | XLA compilations | first call (s) | second call (s) |\n|---|---|---:|---:|---:|")
    for r in rows:
        print(f"| {r['epoch']} | `{r['call']}` | {r['compilations']} | {r['first_s']} | {r['second_s']} |")


if __name__ == "__main__":
    main()
