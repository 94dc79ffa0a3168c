"""Make the Lambert reference data of tests/data, solved by pykep 3.0.1 (Izzo, C++).

lambert_pykep.npz: 10,000 random problems from LEO to beyond GEO: |r1|, |r2| uniform in [6600, 60000] km,
directions uniform on the sphere; tof = f * 2*pi*sqrt(a_m^3/mu) with a_m = s/2 (the minimum-energy
ellipse) and f log-uniform in [0.05, 4], so that 0, 1 and 2 revolutions are all exercised; half prograde,
half retrograde (pykep's cw=True). mu = 398600.4418.

lambert_pykep_near_degenerate.npz: 5,000 problems whose transfer angle is within 3 degrees of 0 or of
360 degrees (lambda within about 1e-3 of +1 or -1): |r1| uniform in [6600, 60000] km, its direction
uniform on the sphere, r2's direction that of r1 turned by theta about a random perpendicular axis,
theta log-uniform in [0.001, 3] degrees, |r2| = |r1| times a factor uniform in [0.8, 1.25]; tof and the
direction of motion as above (the retrograde half then has transfer angles near 360 degrees).

pykep is asked for up to 2 revolutions; its solutions are stored in the order [0 rev, 1 left, 1 right,
2 left, 2 right], NaN where it has none (revs above its Nmax) and where its iterations did not converge:
each solution is propagated with pykep's own propagate_lagrangian and kept only if it lands within
1e-6 |r2| of r2 (near T_min pykep can return an unconverged branch after its 15 iterations; in the
near-degenerate set 3 of them miss r2 by 1,800-15,000 km).

Run (pykep needs the import fix in BENCHMARKS.md):  python tools/make_lambert_reference.py
"""
from pathlib import Path

import numpy as np
import pykep as pk

MAX_REVS, MU = 2, 398600.4418
DATA = Path(__file__).resolve().parents[1] / "tests" / "data"


def directions(rng, n):
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def random_geometries(rng, n):
    return directions(rng, n) * rng.uniform(6600, 60000, (n, 1)), directions(rng, n) * rng.uniform(6600, 60000, (n, 1))


def near_degenerate_geometries(rng, n):
    d1 = directions(rng, n)
    axis = directions(rng, n)
    axis -= np.sum(axis * d1, axis=1, keepdims=True) * d1
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    theta = np.radians(10 ** rng.uniform(-3, np.log10(3), n))[:, None]
    radius = rng.uniform(6600, 60000, (n, 1))
    return d1 * radius, (d1 * np.cos(theta) + axis * np.sin(theta)) * radius * rng.uniform(0.8, 1.25, (n, 1))


def make(name, geometries, n, seed):
    rng = np.random.default_rng(seed)
    r1, r2 = geometries(rng, n)
    c = np.linalg.norm(r2 - r1, axis=1)
    s = 0.5 * (np.linalg.norm(r1, axis=1) + np.linalg.norm(r2, axis=1) + c)
    tof = np.exp(rng.uniform(np.log(0.05), np.log(4.0), n)) * 2 * np.pi * np.sqrt((s / 2) ** 3 / MU)
    cw = rng.random(n) < 0.5
    width = 1 + 2 * MAX_REVS  # [0 rev, 1 left, 1 right, 2 left, 2 right]
    v1 = np.full((n, width, 3), np.nan)
    v2 = np.full((n, width, 3), np.nan)
    dropped = 0
    for i in range(n):
        lp = pk.lambert_problem(r0=r1[i], r1=r2[i], tof=tof[i], mu=MU, cw=bool(cw[i]), multi_revs=MAX_REVS)
        for k, (a, b) in enumerate(zip(lp.v0, lp.v1)):
            landed = np.asarray(pk.propagate_lagrangian(rv=[r1[i], a], tof=tof[i], mu=MU)[0])
            if np.linalg.norm(landed - r2[i]) <= 1e-6 * np.linalg.norm(r2[i]):
                v1[i, k], v2[i, k] = a, b
            elif np.all(np.isfinite(a)):
                dropped += 1
    out = DATA / name
    np.savez_compressed(out, r1=r1, r2=r2, tof=tof, cw=cw, mu=MU, v1=v1, v2=v2)
    print(f"wrote {out}: {n} problems, solutions per revs: {np.isfinite(v1[:, :, 0]).sum(0)}, {dropped} pykep solutions dropped (they miss r2)")


if __name__ == "__main__":
    make("lambert_pykep.npz", random_geometries, 10_000, 20261213)
    make("lambert_pykep_near_degenerate.npz", near_degenerate_geometries, 5_000, 20261214)
