"""Benchmark: `hj.sgp4` against python-sgp4's raw `SatrecArray`, 10,000 satellites x 1,440 times.

Both run the same compiled SGP4 (python-sgp4's C++); what is measured is homa_jax's overhead: reading a
TLE catalogue with the strict reader, building the records, propagating with error checks (common epoch,
one vectorised call; and per-satellite epochs, one call per satellite), and the TEME -> GCRF states.
Run: python benchmarks/sgp4.py [N_SATELLITES] [N_TIMES]   (default 10000 1440)
"""
import sys
import time

from _common import best_of, machine  # first: it keeps this file from shadowing the sgp4 package

import numpy as np  # noqa: E402
from sgp4.api import Satrec, SatrecArray  # noqa: E402

import homa_jax as hj  # noqa: E402

EPOCH = "2024-03-01T00:00:00Z"


def catalogue_text(n, seed=0):
    """n TLEs (LEO to GEO, one day around EPOCH) written by homa_jax's own writer."""
    rng = np.random.default_rng(seed)
    parts = []
    for k in range(n):
        a = rng.choice([rng.uniform(6700, 7800), rng.uniform(20000, 27000), rng.uniform(42000, 42300)])
        tle = hj.sgp4.from_mean_elements(
            satnum=k + 1, epoch=f"2024-02-29T{rng.integers(0, 24):02d}:{rng.integers(0, 60):02d}:00Z",
            inclination_deg=rng.uniform(0, 110), raan_deg=rng.uniform(0, 360), eccentricity=rng.uniform(0, 0.02),
            argp_deg=rng.uniform(0, 360), mean_anomaly_deg=rng.uniform(0, 360), semi_major_axis_km=a,
            bstar=rng.uniform(0, 1e-4) if a < 8000 else 0.0, name=f"SAT {k + 1}")
        parts.append(tle.to_text())
    return "".join(parts)


def main(n_sat=10_000, n_times=1440):
    print(f"# {n_sat} satellites x {n_times} times; {machine()}")
    text = catalogue_text(n_sat)
    minutes = np.arange(n_times, dtype=float)

    t = time.perf_counter()
    sats = hj.sgp4.load(text)
    t_load = time.perf_counter() - t
    lines = text.splitlines()
    t = time.perf_counter()
    raw_sats = [Satrec.twoline2rv(lines[i + 1], lines[i + 2]) for i in range(0, len(lines), 3)]
    t_raw_load = time.perf_counter() - t
    raw_array = SatrecArray(raw_sats)
    jd1, jd2 = hj.time.parse_epoch(EPOCH)
    jd, fr = np.full(n_times, jd1), jd2 + minutes / 1440.0

    runs = {"raw": lambda: raw_array.sgp4(jd, fr), "ours": lambda: hj.sgp4.propagate(sats, minutes, since=EPOCH),
            "own": lambda: hj.sgp4.propagate(sats, minutes),
            "gcrf": lambda: hj.sgp4.states(sats, minutes, since=EPOCH, frame="gcrf")}
    best = {k: float("inf") for k in runs}
    for _ in range(3):  # interleaved, so that a noisy moment on this shared machine hits every path alike
        for k, fn in runs.items():
            best[k] = min(best[k], best_of(fn, repeat=1))
    t_raw, t_ours, t_own_epochs, t_gcrf = best["raw"], best["ours"], best["own"], best["gcrf"]

    e_raw, r_raw, _ = raw_array.sgp4(jd, fr)
    r_ours, _ = hj.sgp4.propagate(sats, minutes, since=EPOCH, on_error="nan")
    ok = e_raw == 0
    agree = np.abs(r_ours[ok] - r_raw[ok]).max()

    props = n_sat * n_times
    rows = [
        ("python-sgp4 SatrecArray, common times (baseline)", t_raw),
        ("hj.sgp4.propagate, common epoch", t_ours),
        ("hj.sgp4.propagate, each satellite's own epoch", t_own_epochs),
        ("hj.sgp4.states, GCRF (TEME -> GCRF by ERFA)", t_gcrf),
    ]
    print(f"| path | time (s) | propagations/s | vs baseline |\n|---|---|---|---|")
    for label, sec in rows:
        print(f"| {label} | {sec:.3f} | {props / sec / 1e6:.2f} M | {sec / t_raw:.3f}x |")
    print(f"| reading {n_sat} TLEs: hj.sgp4.load (strict reader + sgp4init) | {t_load:.3f} | | "
          f"{t_load / t_raw_load:.2f}x Satrec.twoline2rv loop ({t_raw_load:.3f} s) |")
    print(f"overhead of hj.sgp4.propagate over raw SatrecArray: {100 * (t_ours / t_raw - 1):+.1f} % "
          f"(target <= +10 %); positions agree to {agree:.1e} km; {int((~ok).sum())} failed lanes")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
