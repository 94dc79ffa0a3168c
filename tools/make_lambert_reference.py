"""Make tests/data/lambert_pykep.npz: 10,000 random Lambert problems solved by pykep 3.0.1 (Izzo, C++).

Geometries from LEO to beyond GEO: |r1|, |r2| uniform in [6600, 60000] km, directions uniform on the
sphere; tof = f * 2*pi*sqrt(a_m^3/mu) with a_m = s/2 (the minimum-energy ellipse) and f log-uniform in
[0.05, 4], so that 0, 1 and 2 revolutions are all exercised; half prograde, half retrograde (pykep's
cw=True). mu = 398600.4418. pykep is asked for up to 2 revolutions; its solutions are stored in the
order [0 rev, 1 left, 1 right, 2 left, 2 right], NaN where it has none (revs above its Nmax).

Run (pykep needs the import fix in BENCHMARKS.md):  python tools/make_lambert_reference.py
"""
from pathlib import Path

import numpy as np
import pykep as pk

N, MAX_REVS, MU, SEED = 10_000, 2, 398600.4418, 20261213
OUT = Path(__file__).resolve().parents[1] / "tests" / "data" / "lambert_pykep.npz"


def main():
    rng = np.random.default_rng(SEED)
    def directions(n):
        d = rng.normal(size=(n, 3))
        return d / np.linalg.norm(d, axis=1, keepdims=True)
    r1 = directions(N) * rng.uniform(6600, 60000, (N, 1))
    r2 = directions(N) * rng.uniform(6600, 60000, (N, 1))
    c = np.linalg.norm(r2 - r1, axis=1)
    s = 0.5 * (np.linalg.norm(r1, axis=1) + np.linalg.norm(r2, axis=1) + c)
    tof = np.exp(rng.uniform(np.log(0.05), np.log(4.0), N)) * 2 * np.pi * np.sqrt((s / 2) ** 3 / MU)
    cw = rng.random(N) < 0.5
    k = 1 + 2 * MAX_REVS
    v1 = np.full((N, k, 3), np.nan)
    v2 = np.full((N, k, 3), np.nan)
    for i in range(N):
        lp = pk.lambert_problem(r0=r1[i], r1=r2[i], tof=tof[i], mu=MU, cw=bool(cw[i]), multi_revs=MAX_REVS)
        a, b = np.asarray(lp.v0), np.asarray(lp.v1)
        v1[i, : len(a)] = a
        v2[i, : len(b)] = b
    np.savez_compressed(OUT, r1=r1, r2=r2, tof=tof, cw=cw, mu=MU, v1=v1, v2=v2)
    print(f"wrote {OUT}: {N} problems, solutions per revs: {np.isfinite(v1[:, :, 0]).sum(0)}")


if __name__ == "__main__":
    main()
