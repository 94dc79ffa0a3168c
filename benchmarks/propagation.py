"""Benchmark: batched propagation of LEO populations (two-body + J2, one day) against peers, one run.

Side by side: homa_jax `propagate_batch` (fixed steps over the population: RK8, Adams-Bashforth-Moulton
order 10 and Stormer-Cowell order 12), on both cores and on one, heyoka's batch mode
(`taylor_adaptive_batch`, SIMD lanes) in one process and in two at once, scipy's DOP853 in a Python loop, and a naive
`jax.vmap` over adaptive diffrax (`hj.propagate`). Each at the setting that gives about 1 mm after one
day against a tight reference (heyoka at tol 1e-15 on 64 orbits). Also: a batch with pathological
lanes (near-radial, falling into the Earth) against a clean one, the compiled memory of homa_jax's batch,
a 20x20 + Sun + Moon model on 1,024 orbits against heyoka's own model of those terms (`full_model`), and
outputs at every step of stormer12 against heyoka's `propagate_grid` on the same times (`dense`), each orbit's
state transition matrix and a gradient through the batch against heyoka's variational equations (`gradients`), and
a mixed LEO/MEO/GEO population, where one step sized for LEO wastes work on the high orbits:
`propagate_batch` with that step, and with a step per lane (classes of steps), against heyoka (whose
batch mode steps each lane on its own).
J2 and mixed tables: every method's best over three rounds in which all of them run in turn (this
machine's speed wanders by a third within minutes); then stormer12 and heyoka at the same time, each
pinned to its own core, in three rounds with the cores swapped between them.
Run: python benchmarks/propagation.py [N_LARGE] [--table-only | --mixed-only | --full-only | --pathological-only |
--dense-only | --gradients-only]
(default 10000; --table-only stops after the J2 throughput table, --mixed-only runs the mixed population alone,
--pathological-only the batch with near-radial lanes alone,
--full-only the 20x20 + Sun + Moon model alone, each scheme at its step for 1 mm, --dense-only the outputs at every
step alone, --gradients-only the state transition matrices and gradients alone)
"""
import os
import sys

sys.path.append(os.path.dirname(os.path.abspath(__file__)))  # last: spawned heyoka workers find _common too
from _common import best_of, machine  # noqa: E402  (before homa_jax: benchmarks/sgp4.py must not shadow sgp4)

import time  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

import homa_jax as hj  # noqa: E402

MU, RE, J2 = hj.EARTH.mu, hj.EARTH.gravity_radius, hj.EARTH.zonal[0]  # J2 at its own reference radius
DAY = 86400.0
ROUNDS = 3  # of the J2 and mixed tables, each method best of 2 calls per round
ONE_MM = 1e-6


def population(n, seed=0, radial=0):
    rng = np.random.default_rng(seed)
    a = rng.uniform(6800.0, 8000.0, n)
    e = np.minimum(rng.uniform(0.0, 0.05, n), 1 - 6578.0 / a)
    coe = np.stack([a, e, rng.uniform(0, np.pi, n), *rng.uniform(0, 2 * np.pi, (3, n))], -1)
    x = np.array(hj.coe_to_rv(coe, MU))
    if radial:  # near-radial lanes: mostly radial velocity, perigee far inside the Earth
        x[:radial, 3:] = x[:radial, :3] / np.linalg.norm(x[:radial, :3], axis=-1, keepdims=True) * 1.0
    return x


def mixed_population(n, seed=0):
    """60 % LEO (as `population`), 25 % MEO (a 25,500-29,600 km, e < 0.01) and 15 % GEO (a within 50 km of
    42,164, e < 0.001), interleaved at random, random orientations."""
    rng = np.random.default_rng(seed)
    kind = rng.choice(3, n, p=[0.6, 0.25, 0.15])
    x = population(n, seed=seed)
    a = np.where(kind == 1, rng.uniform(25500.0, 29600.0, n), rng.uniform(42114.0, 42214.0, n))
    e = np.where(kind == 1, rng.uniform(0.0, 0.01, n), rng.uniform(0.0, 0.001, n))
    coe = np.stack([a, e, rng.uniform(0, np.pi, n), *rng.uniform(0, 2 * np.pi, (3, n))], -1)
    high = kind > 0
    x[high] = np.array(hj.coe_to_rv(coe[high], MU))
    return x


def perigee_steps(x0, step_leo):
    """A step per lane: `step_leo` for a perigee of 6,578 km (the lowest of `population`), growing as the
    time scale of the perigee pass, (r_p / 6578 km)^(3/2)."""
    coe = np.asarray(hj.rv_to_coe(x0, MU))
    return step_leo * (coe[:, 0] * (1.0 - coe[:, 1]) / 6578.0) ** 1.5


def j2_rhs(t, s):
    x, y, z = s[0], s[1], s[2]
    r2 = x * x + y * y + z * z
    r3 = r2 * np.sqrt(r2)
    k = 1.5 * J2 * RE * RE / r2
    z2 = z * z / r2
    g = -MU / r3 * (1 + k * (1 - 5 * z2))
    return [s[3], s[4], s[5], g * x, g * y, -MU / r3 * (1 + k * (3 - 5 * z2)) * z]


def j2_system():
    """heyoka's equations of two-body + J2 motion, with homa_jax's constants."""
    import heyoka as hy

    x, y, z, vx, vy, vz = hy.make_vars("x", "y", "z", "vx", "vy", "vz")
    r2 = x * x + y * y + z * z
    k = 1.5 * J2 * RE * RE / r2
    z2 = z * z / r2
    r3 = r2 * hy.sqrt(r2)
    g = -MU / r3 * (1.0 + k * (1.0 - 5.0 * z2))
    return [(x, vx), (y, vy), (z, vz), (vx, g * x), (vy, g * y), (vz, -MU / r3 * (1.0 + k * (3.0 - 5.0 * z2)) * z)]


def heyoka_run(x0, tol, barrier=None, repeat=1):
    """(final states, best seconds of `repeat` runs) of heyoka's batch mode; the clock starts after the
    integrator is built (and, with a barrier, once every process has built its own)."""
    return heyoka_batches(j2_system(), x0, tol, barrier, repeat)


def heyoka_batches(sys_, x0, tol, barrier=None, repeat=1, **options):
    """(final states after a day, best seconds of `repeat` runs) of heyoka's `taylor_adaptive_batch` for the
    system sys_, the population in SIMD batches; the clock starts once the integrator is built (and the
    barrier passed)."""
    run, out = heyoka_runner(sys_, x0, tol, **options)
    if barrier is not None:
        barrier.wait()
    return out, best_of(run, repeat)


def heyoka_runner(sys_, x0, tol, grid=None, **options):
    """(run, out) for heyoka's `taylor_adaptive_batch` on the system sys_, built once: run() propagates x0 in
    SIMD batches (the last padded with its last orbit) for a day, or over the times of `grid`, into out:
    the final states (N, 6), or the states at those times (N, len(grid), 6). For variational equations of
    order 1 (`hy.var_ode_sys`), each orbit's sensitivities start at the identity, and out holds the state
    transition matrices after a day (N, 6, 6)."""
    import heyoka as hy

    b = hy.recommended_simd_size()
    xs = np.concatenate([x0, np.repeat(x0[-1:], (-len(x0)) % b, 0)])
    ta = hy.taylor_adaptive_batch(sys_, np.ascontiguousarray(xs[:b].T), tol=tol, **options)
    variational = ta.state.shape[0] > 6
    identity = np.repeat(np.eye(6).reshape(36, 1), b, 1)
    states = np.empty((len(xs),) + (() if grid is None else (len(grid),)) + ((6, 6) if variational else (6,)))
    times = None if grid is None else np.ascontiguousarray(np.repeat(grid[:, None], b, 1))

    def run():
        for i in range(0, len(xs), b):
            ta.set_time(np.zeros(b))
            ta.state[:6] = xs[i:i + b].T
            if variational:
                ta.state[6:] = identity
            if grid is not None:
                states[i:i + b] = np.transpose(ta.propagate_grid(times)[-1], (2, 0, 1))
                continue
            ta.propagate_until(np.full(b, DAY))
            states[i:i + b] = np.transpose(ta.state[6:].reshape(6, 6, b), (2, 0, 1)) if variational else ta.state.T
    return run, states[:len(x0)]


def _heyoka_part(x0, tol, barrier, queue, i, repeat, cpu=None):
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    queue.put((i, *heyoka_run(x0, tol, barrier, repeat)))


def heyoka_processes(x0, tol, k=2, repeat=1):
    """heyoka's batch mode on k processes at once, a part of the population each: (final states, the
    slowest part's best seconds of `repeat` runs, run at the same time). heyoka's own thread
    ensemble copies the integrator per SIMD batch and runs slower than one core here, so separate processes
    are the fair use of the machine."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    barrier, queue = ctx.Barrier(k), ctx.Queue()
    procs = [ctx.Process(target=_heyoka_part, args=(part, tol, barrier, queue, i, repeat))
             for i, part in enumerate(np.array_split(x0, k))]
    for p in procs:
        p.start()
    results = sorted(queue.get() for _ in procs)
    for p in procs:
        p.join()
    return np.concatenate([r[1] for r in results]), max(r[2] for r in results)


def _pin(cpus):
    """Every thread of this process (XLA's included) on the CPUs `cpus` (Linux)."""
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), cpus)
        except OSError:  # a thread that has just ended
            pass


def side_by_side(x0, step, scheme, tol, repeat=10, rounds=ROUNDS):
    """(homa_jax seconds, heyoka seconds), each the best of `repeat` runs in each of `rounds` rounds, at the
    same time: homa_jax (threads=1) pinned to one core, heyoka's batch mode in a process pinned to the other,
    the two cores swapped between rounds (their speeds here swing apart for seconds at a time)."""
    import multiprocessing as mp

    cpus = sorted(os.sched_getaffinity(0))
    ctx = mp.get_context("spawn")
    run = homa_run(x0, step, scheme=scheme, threads=1)
    run()
    best = [np.inf, np.inf]
    for r in range(rounds):
        mine, theirs = cpus[r % 2], cpus[1 - r % 2]
        barrier, queue = ctx.Barrier(2), ctx.Queue()
        peer = ctx.Process(target=_heyoka_part, args=(x0, tol, barrier, queue, 0, repeat, theirs))
        peer.start()
        _pin({mine})
        try:
            barrier.wait()
            best[0] = min(best[0], best_of(run, repeat))
        finally:
            _pin(set(cpus))
        best[1] = min(best[1], queue.get()[2])
        peer.join()
    return tuple(best)


def scipy_run(x0, rtol):
    from scipy.integrate import solve_ivp

    t0 = time.perf_counter()
    out = np.array([solve_ivp(j2_rhs, (0.0, DAY), x, method="DOP853", rtol=rtol, atol=rtol * 1e-3).y[:, -1]
                    for x in x0])
    return out, time.perf_counter() - t0


def day_batch(x0, step, model, scheme="rk8", threads=None):
    """`propagate_batch` of x0 for a day, only the final state saved; step is one number or one per lane."""
    save_every = int(np.ceil(DAY / np.max(step) - 1e-9))
    return hj.propagate_batch(x0, DAY, model, step_s=step, save_every=save_every, scheme=scheme, threads=threads)


def homa_run(x0, step, model=None, scheme="rk8", threads=None):
    """A call that propagates x0 for a day (`day_batch`, J2 by default) and blocks until done."""
    model = model or hj.ForceModel(gravity="J2")
    return lambda: jax.block_until_ready(day_batch(x0, step, model, scheme, threads))


def homa_batch(x0, step, model=None, scheme="rk8", repeat=2, threads=None):
    """(final states, best seconds, result, compilation seconds: the first call less the best) of
    `homa_run`."""
    run = homa_run(x0, step, model, scheme, threads)
    t = time.perf_counter()
    res = run()
    first = time.perf_counter() - t
    best = best_of(run, repeat=repeat)
    return np.asarray(res.states[:, -1]), best, res, max(first - best, 0.0)


def best_in_rounds(methods, rounds=ROUNDS):
    """{label: (best seconds, compile seconds or None)} for methods {label: fn() -> (seconds, compile or
    None)}: every method once in each round, in turn, so that the machine's slow spells fall on all alike."""
    best = {}
    for _ in range(rounds):
        for label, fn in methods.items():
            t, c = fn()
            best[label] = (min(t, best[label][0]), best[label][1]) if label in best else (t, c)
    return best


def heyoka_methods(x0, tol):
    """heyoka's batch mode on one process and on two, as `best_in_rounds` methods (2 runs a round each)."""
    return {"heyoka taylor_adaptive_batch (1 process)": lambda: (heyoka_run(x0, tol, repeat=2)[1], None),
            "heyoka taylor_adaptive_batch (2 processes)": lambda: (heyoka_processes(x0, tol, repeat=2)[1], None)}


def diffrax_vmap(x0, rtol):
    model = hj.ForceModel(gravity="J2")
    ts = np.array([0.0, DAY])
    run = lambda: jax.block_until_ready(hj.propagate(x0, ts, model, rtol=rtol, atol=rtol))
    out = np.asarray(run())[:, -1]
    return out, best_of(run, repeat=1)


def miss_mm(a, b):
    return np.linalg.norm(a[:, :3] - b[:, :3], axis=-1).max() / ONE_MM


MULTISTEP = {"adams10": (30.0, 36.0, 40.0, 43.2, 45.0, 48.0), "stormer12": (60.0, 64.0, 72.0, 80.0, 86.4, 90.0)}


def multistep_steps(ref_x, ref):
    """For each multistep scheme, the longest step (s) that gives at most 1 mm after a day on the reference
    orbits."""
    return {scheme: max(s for s in steps if miss_mm(homa_batch(ref_x, s, scheme=scheme)[0], ref) <= 1.0)
            for scheme, steps in MULTISTEP.items()}


def mixed(n_large, leo_steps):
    """The mixed LEO/MEO/GEO table: each multistep scheme with its LEO step on every lane and with per-lane
    steps, against heyoka; settings again for at most 1 mm against heyoka at tol 1e-15 on 64 mixed orbits."""
    ref_x = mixed_population(64, seed=1)
    ref, _ = heyoka_run(ref_x, 1e-15)
    tol_hy = max(t for t in (1e-10, 1e-11, 1e-12, 1e-13) if miss_mm(heyoka_run(ref_x, t)[0], ref) <= 1.0)
    print("\nmixed population (60 % LEO, 25 % MEO, 15 % GEO): per-lane steps s x (r_p / 6578 km)^1.5; "
          f"heyoka tol {tol_hy:g}; heyoka's lanes sorted by semi-major axis (its SIMD batches then hold alike orbits)")
    per_lane = {}
    for scheme, step in leo_steps.items():
        misses = {s: miss_mm(homa_batch(ref_x, perigee_steps(ref_x, s), scheme=scheme)[0], ref)
                  for s in (step, 0.9 * step, 0.8 * step)}
        per_lane[scheme] = max(s for s, miss in misses.items() if miss <= 1.0)
        uniform_miss = miss_mm(homa_batch(ref_x, step, scheme=scheme)[0], ref)
        print(f"{scheme}: {step:g} s on every lane misses by {uniform_miss:.2f} mm; per-lane steps from "
              f"{per_lane[scheme]:g} s by {misses[per_lane[scheme]]:.2f} mm")
    rows, pinned = [], []
    for n in (1024, n_large):
        x0 = mixed_population(n)
        methods = {}
        for scheme, step in leo_steps.items():
            methods[f"homa_jax {scheme}, {step:g} s on every lane (both cores)"] = (
                lambda step=step, scheme=scheme: homa_batch(x0, step, scheme=scheme)[1::2])
            for threads, cores in ((None, "both cores"), (1, "1 core")):
                methods[f"homa_jax {scheme}, per-lane steps ({cores})"] = (
                    lambda scheme=scheme, threads=threads: homa_batch(
                        x0, perigee_steps(x0, per_lane[scheme]), scheme=scheme, threads=threads)[1::2])
        by_a = x0[np.argsort(np.asarray(hj.rv_to_coe(x0, MU))[:, 0])]
        methods.update(heyoka_methods(by_a, tol_hy))
        rows += [(n, label, t, c) for label, (t, c) in best_in_rounds(methods).items()]
        t, t_peer = side_by_side(by_a, perigee_steps(by_a, per_lane["stormer12"]), "stormer12", tol_hy)
        pinned.append(f"side by side at {n}, each pinned to its own core: homa_jax stormer12 per-lane steps "
                      f"{n / t:,.0f} orbit-days/s, heyoka {n / t_peer:,.0f}: {t_peer / t:.2f}")
    print("\n| orbits | method | orbit-days/s | vs heyoka, same cores | compile (s) |\n|---|---|---:|---:|---:|")
    for n, label, t, c in rows:
        peer = next(u for m, lab, u, _ in rows if m == n and lab.startswith("heyoka")
                    and ("(1 process" in lab) == ("1 core" in label))
        ratio = "" if label.startswith("heyoka") else f"{peer / t:.2f}"
        print(f"| {n} | {label} | {n / t:,.0f} | {ratio} | {'' if c is None else f'{c:.1f}'} |")
    print("\n".join(pinned))


def heyoka_full_run(x0, tol, epoch_tt_s):
    """(final states, seconds) of heyoka's batch mode in its own 20x20 + Sun + Moon model: EGM2008 to degree
    and order 20 in the ITRS (its IAU 2000/2006 rotation with EOP), the Moon from ELP2000, the Sun from
    VSOP2013 (the Earth-Moon barycentre, less the Moon's share), in compact mode."""
    import heyoka as hy

    mu_sun, mu_moon, au = 1.32712440018e11, 4902.800066, 149597870.7
    x, y, z, vx, vy, vz = hy.make_vars("x", "y", "z", "vx", "vy", "vz")
    centuries = (hy.time + epoch_tt_s) / (86400.0 * 36525.0)
    acc = hy.model.rot_itrs_icrs(hy.model.egm2008_acc(hy.model.rot_icrs_itrs([x, y, z], centuries), 20, 20, MU, RE),
                                 centuries)
    moon = hy.model.rot_fk5j2000_icrs(hy.model.elp2000_cartesian_fk5(centuries))
    emb = hy.model.vsop2013_cartesian_icrf(3, centuries / 10.0, 1e-8)[:3]
    sun = [-au * e + mu_moon / (MU + mu_moon) * m for e, m in zip(emb, moon)]
    for mu_b, s in ((mu_sun, sun), (mu_moon, moon)):
        d = [si - ri for si, ri in zip(s, (x, y, z))]
        dn3, sn3 = hy.sum([di * di for di in d]) ** 1.5, hy.sum([si * si for si in s]) ** 1.5
        acc = [ai + mu_b * (di / dn3 - si / sn3) for ai, di, si in zip(acc, d, s)]
    sys_ = [(x, vx), (y, vy), (z, vz), (vx, acc[0]), (vy, acc[1]), (vz, acc[2])]
    return heyoka_batches(sys_, x0, tol, compact_mode=True)


def full_model(n=1024):
    """20x20 + Sun + Moon (DE421), one day: rk8, adams10 and stormer12 at the largest step that stays within 1 mm of
    the adaptive propagator (`hj.propagate`, Dopri8 at rtol 1e-13) in the same model on 8 orbits, then
    their rates on n orbits."""
    epoch = "2024-03-01T00:00:00Z"
    model = hj.ForceModel(gravity=(20, 20), third_bodies=("sun", "moon"), epoch=epoch, table_span_days=(-0.1, 1.1))
    ref_x = population(8, seed=1)
    t = time.perf_counter()
    ref = np.asarray(hj.propagate(ref_x, np.array([0.0, DAY]), model, rtol=1e-13, atol=1e-13))[:, -1]
    print(f"20x20 + Sun + Moon reference (8 orbits, adaptive Dopri8 rtol 1e-13): {time.perf_counter() - t:.1f} s")
    print("\n| scheme | step (s) | miss after one day, 8 orbits (mm) | orbit-days/s, "
          f"{n} orbits (both cores) | compile (s) |\n|---|---:|---:|---:|---:|")
    x0 = population(n)
    rates = {}
    for scheme, steps in (("rk8", (60.0, 90.0, 120.0)), ("adams10", (20.0, 30.0, 45.0)),
                          ("stormer12", (30.0, 36.0, 40.0, 45.0))):
        misses = {h: miss_mm(homa_batch(ref_x, h, model, scheme=scheme, repeat=1)[0], ref) for h in steps}
        h = max([h for h, m in misses.items() if m <= 1.0] or [min(steps)])
        _, t_run, _, c = homa_batch(x0, h, model, scheme=scheme, repeat=1)
        _, t_one, _, _ = homa_batch(x0, h, model, scheme=scheme, repeat=1, threads=1)
        rates[scheme] = (n / t_run, n / t_one)
        print(f"| {scheme} | {h:g} | {misses[h]:.3f} (at the other steps: "
              f"{', '.join(f'{k:g} s {v:.3g}' for k, v in misses.items() if k != h)}) | {n / t_run:,.1f} "
              f"(1 core: {n / t_one:,.1f}) | {c:.1f} |")
    # heyoka in its own model: the tolerance for 1 mm against itself at 1e-15 on the same 8 orbits
    from homa_jax.time import parse_epoch, utc_to_tt

    tt = utc_to_tt(*parse_epoch(epoch))
    epoch_tt_s = ((tt[0] - 2451545.0) + tt[1]) * DAY
    hy_ref, _ = heyoka_full_run(ref_x, 1e-15, epoch_tt_s)
    hy_miss = {tol: miss_mm(heyoka_full_run(ref_x, tol, epoch_tt_s)[0], hy_ref) for tol in (1e-12, 1e-13)}
    tol = max([t for t, m in hy_miss.items() if m <= 1.0] or [1e-13])
    m = 32
    _, t_hy = heyoka_full_run(population(m), tol, epoch_tt_s)
    print(f"| heyoka taylor_adaptive_batch, compact mode, 1 process ({m} orbits timed) | tol {tol:g} | "
          f"{hy_miss[tol]:.3f} against its tol 1e-15 (1e-12: {hy_miss[1e-12]:.3g}) | {m / t_hy:,.1f} | |")
    for scheme, (both, one) in rates.items():
        print(f"homa_jax {scheme}: 1 core / heyoka 1 process {one / (m / t_hy):.1f}x; both cores {both / (m / t_hy):.1f}x")


def pathological(steps):
    """Each scheme (steps: scheme -> step) on 1,024 orbits of which 10 are near-radial, against a clean batch,
    the two in turn in each of `ROUNDS` rounds (best of 5 calls a round); returns the pathological batch."""
    bad, clean = population(1024, radial=10), population(1024)
    for scheme, h in steps.items():
        runs = {name: homa_run(x, h, scheme=scheme) for name, x in (("clean", clean), ("bad", bad))}
        res = runs["bad"]()
        best = best_in_rounds({name: lambda run=run: (best_of(run, repeat=5), None) for name, run in runs.items()})
        t_bad, t_clean = best["bad"][0], best["clean"][0]
        status = np.asarray(res.status)
        print(f"pathological batch (10 near-radial lanes of 1024), {scheme}: {t_bad:.4f} s vs clean {t_clean:.4f} s "
              f"({t_bad / t_clean:.2f}x); lanes flagged impact: {int((status == hj.Status.IMPACT).sum())}, "
              f"non-finite: {int((status == hj.Status.NON_FINITE).sum())}")
    return bad


def dense(step, tol_hy, n=1024):
    """An output at every step of stormer12 (1 mm after a day at `step`) on n LEO orbits, against heyoka's
    `propagate_grid` at tol_hy on the same times, in turn in `ROUNDS` rounds; each one's largest miss over the
    grid against heyoka at tol 1e-15 on 64 of the orbits."""
    x0 = population(n)
    grid = step * np.arange(int(np.ceil(DAY / step - 1e-9)) + 1)
    def homa(threads):
        return lambda: jax.block_until_ready(hj.propagate_batch(x0, DAY, hj.ForceModel(gravity="J2"), step_s=step,
                                                                scheme="stormer12", threads=threads))
    compile_s = {}
    for threads in (None, 1):
        t = time.perf_counter()
        homa(threads)()
        compile_s[threads] = time.perf_counter() - t
    run_ref, ref = heyoka_runner(j2_system(), x0[:64], 1e-15, grid)
    run_ref()
    peer, peer_states = heyoka_runner(j2_system(), x0, tol_hy, grid)
    peer()
    miss = {name: np.max(np.abs(states[:64, :, :3] - ref[:, :, :3])) * 1e6
            for name, states in (("homa_jax", np.asarray(homa(1)().states)), ("heyoka", peer_states))}
    best = best_in_rounds({"homa_jax stormer12 (both cores)": lambda: (best_of(homa(None), repeat=2), None),
                           "homa_jax stormer12 (1 core)": lambda: (best_of(homa(1), repeat=2), None),
                           f"heyoka propagate_grid, tol {tol_hy:g} (1 process)": lambda: (best_of(peer), None)})
    print(f"\noutputs at every step ({len(grid)} per orbit, {step:g} s apart), {n} LEO orbits, J2, one day; largest "
          f"miss over the grid against heyoka at 1e-15 (64 orbits): homa_jax {miss['homa_jax']:.2f} mm, heyoka "
          f"{miss['heyoka']:.2f} mm\n\n| method | orbit-days/s | compile (s) |\n|---|---:|---:|")
    for label, (t, _) in best.items():
        c = max(compile_s[None if "both" in label else 1] - t, 0.0) if label.startswith("homa") else None
        print(f"| {label} | {n / t:,.0f} | {'' if c is None else f'{c:.1f}'} |")
    one, other = best["homa_jax stormer12 (1 core)"][0], next(t for k, (t, _) in best.items() if k.startswith("heyoka"))
    print(f"homa_jax stormer12 1 core / heyoka 1 process, every step written: {other / one:.2f}")


def gradients(step, tol_hy, n=1024):
    """Derivatives of the final states after a day on n LEO orbits (J2): each orbit's state transition matrix
    (6x6) and the gradient of a scalar of the whole batch (`jax.grad`), from stormer12 under `jax.jit` (one
    program, one core), against heyoka's variational equations of order 1 in batch mode (one process) at
    tol_hy, in turn in `ROUNDS` rounds; each one's largest relative error in those matrices against heyoka at
    tol 1e-15 on 64 of the orbits."""
    import heyoka as hy
    import jax.numpy as jnp

    x0 = population(n)
    model = hj.ForceModel(gravity="J2")

    def final(x):
        return day_batch(x, step, model, "stormer12").states[:, -1]

    basis = jnp.broadcast_to(jnp.eye(6)[:, None, :], (6, n, 6))  # component k of every lane
    w = np.random.default_rng(0).normal(size=(n, 6))
    stms = lambda x: jnp.moveaxis(jax.vmap(lambda t: jax.jvp(final, (x,), (t,))[1])(basis), 0, -1)  # (n, 6, 6)
    programs = {"propagation": jax.jit(final), "STMs": jax.jit(stms),
                "gradient": jax.jit(jax.grad(lambda x: jnp.sum(w * final(x))))}
    compile_s, outs = {}, {}
    for name, program in programs.items():
        t = time.perf_counter()
        outs[name] = np.asarray(program(x0))
        compile_s[name] = time.perf_counter() - t

    variational = hy.var_ode_sys(j2_system(), hy.var_args.vars, order=1)
    run_ref, ref = heyoka_runner(variational, x0[:64], 1e-15)
    run_ref()
    peer, peer_stms = heyoka_runner(variational, x0, tol_hy)
    peer()
    error = lambda a: np.max(np.linalg.norm(a[:64] - ref[:64], axis=(1, 2)) / np.linalg.norm(ref[:64], axis=(1, 2)))
    labels = {name: f"homa_jax stormer12, {name} (jit, 1 core)" for name in programs}
    peer_label = f"heyoka variational equations, tol {tol_hy:g} (1 process)"
    timed = {labels[name]: (lambda p=p: (best_of(lambda: jax.block_until_ready(p(x0)), repeat=2), None))
             for name, p in programs.items()}
    timed[peer_label] = lambda: (best_of(peer), None)
    best = best_in_rounds(timed)
    seconds, peer_s = {name: best[label][0] for name, label in labels.items()}, best[peer_label][0]
    # the gradient is w . (each lane's matrix): the two derivatives of homa_jax agree
    grad_vs_stms = np.max(np.abs(outs["gradient"] - np.einsum("ni,nij->nj", w, outs["STMs"])))
    print(f"\nderivatives after one day, {n} LEO orbits, J2, stormer12 {step:g} s: largest relative error of the "
          f"state transition matrices against heyoka's at 1e-15 (64 orbits): homa_jax {error(outs['STMs']):.2g}, "
          f"heyoka {error(peer_stms):.2g}; gradient against w . STM: {grad_vs_stms:.2g}\n\n"
          "| method | orbit-days/s | compile (s) |\n|---|---:|---:|")
    for name, label in labels.items():
        print(f"| {label} | {n / seconds[name]:,.0f} | {max(compile_s[name] - seconds[name], 0.0):.1f} |")
    print(f"| {peer_label} | {n / peer_s:,.0f} | |")
    print(f"homa_jax STMs / heyoka variational, per core: {peer_s / seconds['STMs']:.2f}; gradient: "
          f"{peer_s / seconds['gradient']:.2f}; STMs cost {seconds['STMs'] / seconds['propagation']:.1f}x the "
          f"propagation, the gradient {seconds['gradient'] / seconds['propagation']:.1f}x")


def main(n_large=10_000, table_only=False, mixed_only=False, full_only=False, pathological_only=False,
         dense_only=False, gradients_only=False):
    print(f"# {machine()}")
    if full_only:
        return full_model()
    ref_x = population(64, seed=1)
    ref, _ = heyoka_run(ref_x, 1e-15)
    # settings for about 1 mm at one day, chosen against the reference
    multi = multistep_steps(ref_x, ref)
    if mixed_only:
        return mixed(n_large, multi)
    tol_hy = max(t for t in (1e-10, 1e-11, 1e-12, 1e-13) if miss_mm(heyoka_run(ref_x, t)[0], ref) <= 1.0)
    if dense_only:
        return dense(multi["stormer12"], tol_hy)
    if gradients_only:
        return gradients(multi["stormer12"], tol_hy)
    step = max(s for s in (60.0, 80.0, 90.0, 100.0) if miss_mm(homa_batch(ref_x, s)[0], ref) <= 1.0)
    if pathological_only:
        return pathological({"rk8": step, **multi})
    tol_sp = max(t for t in (1e-11, 1e-12, 1e-13) if miss_mm(scipy_run(ref_x[:8], t)[0], ref[:8]) <= 1.0)
    tol_dx = max(t for t in (1e-11, 1e-12, 1e-13) if miss_mm(diffrax_vmap(ref_x, t)[0], ref) <= 1.0)
    print(f"settings for <= 1 mm after one day: homa_jax rk8 step {step:.0f} s, "
          f"{', '.join(f'{k} step {v:g} s' for k, v in multi.items())}, "
          f"heyoka tol {tol_hy:g}, "
          f"scipy rtol {tol_sp:g}, diffrax rtol {tol_dx:g}")

    rows = []
    for n in (1024, n_large):
        x0 = population(n)
        methods = {f"homa_jax propagate_batch {scheme} ({cores})":
                   (lambda h=h, scheme=scheme, threads=threads: homa_batch(x0, h, scheme=scheme, threads=threads)[1::2])
                   for scheme, h in (("rk8", step), *multi.items())
                   for threads, cores in ((None, "both cores"), (1, "1 core"))}
        methods.update(heyoka_methods(x0, tol_hy))
        rows += [(n, label, n / t, c) for label, (t, c) in best_in_rounds(methods).items()]
        if n == 1024:
            _, t_dx = diffrax_vmap(x0, tol_dx)
            rows.append((n, "diffrax vmap over adaptive Dopri8", n / t_dx, None))
            _, t_sp = scipy_run(x0[:16], tol_sp)
            rows.append((n, "scipy DOP853 loop (16 orbits timed)", 16 / t_sp, None))
    print("\n| orbits | method | orbit-days/s | compile (s) |\n|---|---|---:|---:|")
    for n, label, rate, c in rows:
        print(f"| {n} | {label} | {rate:,.0f} | {'' if c is None else f'{c:.1f}'} |")
    by = {(n, label): rate for n, label, rate, _ in rows}
    rate = lambda n, start: next(r for (m, label), r in by.items() if m == n and label.startswith(start))
    for n in (1024, n_large):
        for scheme in ("rk8", *multi):
            both = rate(n, f"homa_jax propagate_batch {scheme} (both")
            one = rate(n, f"homa_jax propagate_batch {scheme} (1 core")
            print(f"homa_jax {scheme} at {n}: both cores / heyoka on 2 processes "
                  f"{both / rate(n, 'heyoka taylor_adaptive_batch (2'):.2f}; 1 core / heyoka 1 process "
                  f"{one / rate(n, 'heyoka taylor_adaptive_batch (1'):.2f}")
    for n in (1024, n_large):
        t, t_peer = side_by_side(population(n), multi["stormer12"], "stormer12", tol_hy)
        print(f"side by side at {n}, each pinned to its own core: homa_jax stormer12 {n / t:,.0f} orbit-days/s, "
              f"heyoka {n / t_peer:,.0f}: {t_peer / t:.2f}")
    for scheme in ("rk8", *multi):
        h = rate(1024, f"homa_jax propagate_batch {scheme} (both")
        print(f"homa_jax {scheme} at 1024: {h / rate(1024, 'scipy'):.0f}x scipy, {h / rate(1024, 'diffrax'):.1f}x diffrax vmap")
    if table_only:
        return

    dense(multi["stormer12"], tol_hy)
    gradients(multi["stormer12"], tol_hy)
    bad = pathological({"rk8": step, **multi})
    t = time.perf_counter()
    diffrax_vmap(population(64), tol_dx)
    t_dclean = time.perf_counter() - t
    t = time.perf_counter()
    try:
        diffrax_vmap(bad[:64], tol_dx)
        outcome = "finished"
    except Exception as exc:  # diffrax raises when a lane exhausts max_steps, taking the batch with it
        outcome = f"failed ({type(exc).__name__}: max_steps reached)" if "max" in str(exc) else f"failed ({exc})"
    t_dbad = time.perf_counter() - t
    print(f"diffrax vmap, 64 lanes with 10 near-radial: {outcome} after {t_dbad:.2f} s; clean batch {t_dclean:.2f} s "
          "(compilation included in both)")

    f = jax.jit(lambda x: hj.propagate_batch(x, DAY, hj.ForceModel(gravity="J2"), step_s=step,
                                             save_every=int(DAY / step)).states)
    for n in (1024, n_large):
        m = f.lower(population(n)).compile().memory_analysis()
        total = m.temp_size_in_bytes + m.output_size_in_bytes + m.argument_size_in_bytes
        print(f"compiled memory, {n} orbits: {total / 1e6:.1f} MB ({total / n:.0f} bytes per orbit)")
    full_model()
    mixed(n_large, multi)


if __name__ == "__main__":
    numbers = [int(a) for a in sys.argv[1:] if not a.startswith("--")]
    main(*numbers[:1], table_only="--table-only" in sys.argv, mixed_only="--mixed-only" in sys.argv,
         full_only="--full-only" in sys.argv, pathological_only="--pathological-only" in sys.argv,
         dense_only="--dense-only" in sys.argv, gradients_only="--gradients-only" in sys.argv)
