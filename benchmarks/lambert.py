"""Benchmark: homa_jax's batched Lambert solver against pykep's `lambert_problem` and lamberthub's izzo2015.

Run: python benchmarks/lambert.py
Zero-revolution solves per second for batches of 10^3, 10^5 and 10^6 with `hj.lambert` called from Python
(compiled by homa_jax, which splits XLA's temporary memory into 4 MiB blocks on the CPU), at 10^6 also
inside the caller's own `jax.jit` (one combined temporary block, which glibc maps afresh at every call:
the kernel's zeroing of its pages is a large part of a call there; also with glibc's malloc told to keep
freed memory, `KEEP_FREED_MEMORY`, in a subprocess), 2-revolution solves (only those with a solution count),
every solution up to 2 revolutions against pykep's multi_revs=2 call (solutions found per second on both
sides), compilation time beside the rates called from Python, the same on 2 host devices (the
batch sharded with jax.sharding; in a subprocess because the device count is fixed when JAX starts),
reverse-mode gradient cost over the forward cost, the compiled memory per batch size (linear growth
expected) and the page faults per call at 10^6.
pykep and lamberthub are called in Python loops, as a user of those libraries would. pykep 3.0.1 needs
the import fix in BENCHMARKS.md.
"""
import _common  # noqa: F401  (first: keeps benchmarks/sgp4.py from shadowing the sgp4 package)

import json
import os
import sys
import time

import numpy as np

MU = 398600.4418


def problems(n, seed=1):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(2, n, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    r1 = d[0] * rng.uniform(6600, 60000, (n, 1))
    r2 = d[1] * rng.uniform(6600, 60000, (n, 1))
    s = 0.5 * (np.linalg.norm(r1, axis=1) + np.linalg.norm(r2, axis=1) + np.linalg.norm(r2 - r1, axis=1))
    t_min_energy = np.pi * np.sqrt((s / 2) ** 3 / MU)  # half the minimum-energy period
    return r1, r2, t_min_energy * rng.uniform(0.3, 3.0, n)


def time_jax(f, *args, repeat=3, min_seconds=0.3):
    """Best of at least `repeat` calls, and of as many as fit in `min_seconds` (small batches take well
    under a millisecond, where a few calls are at the mercy of this shared machine)."""
    import jax

    jax.block_until_ready(f(*args))
    best, runs, start = float("inf"), 0, time.perf_counter()
    while runs < repeat or time.perf_counter() - start < min_seconds:
        t = time.perf_counter()
        jax.block_until_ready(f(*args))
        best = min(best, time.perf_counter() - t)
        runs += 1
    return best


def compile_and_best(f, *args, repeat=3):
    """(seconds of compilation: the first call less the best, the best call, the first call's result) of f(*args)."""
    import jax

    t = time.perf_counter()
    result = jax.block_until_ready(f(*args))
    first = time.perf_counter() - t
    best = time_jax(f, *args, repeat=repeat)
    return first - best, best, result


# glibc's malloc environment: never return freed memory to the kernel (no mmap for large blocks, no trimming,
# one arena shared by XLA's threads), so each call reuses the pages of the one before
KEEP_FREED_MEMORY = {"MALLOC_MMAP_MAX_": "0", "MALLOC_TRIM_THRESHOLD_": str(10**12), "MALLOC_ARENA_MAX": "1"}


def page_faults_per_call(f, *args, calls=3):
    """Minor page faults (fresh pages mapped by the kernel) per call of f, or None where not measurable."""
    try:
        import resource
    except ImportError:  # not a Unix
        return None
    import jax

    jax.block_until_ready(f(*args))
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(calls):
        jax.block_until_ready(f(*args))
    return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / calls


def homa_rates(sizes, sharded=False):
    """Solves/s of `hj.lambert` called from Python (compiled by homa_jax, which splits XLA's temporary memory
    on the CPU), and at 10^6 also inside the caller's own `jax.jit` (compiled with the caller's options:
    none here)."""
    import jax
    import jax.numpy as jnp

    import homa_jax as hj

    out = {}
    direct = lambda a, b, t: hj.lambert(a, b, t, MU)
    in_own_jit = jax.jit(direct)
    if sharded:
        from jax.sharding import NamedSharding, PartitionSpec as P

        mesh = jax.make_mesh((jax.device_count(),), ("batch",))
        put = lambda x: jax.device_put(x, NamedSharding(mesh, P("batch", *([None] * (x.ndim - 1)))))
    else:
        put = jnp.asarray
    for n in sizes:
        r1, r2, tof = (put(x) for x in problems(n))
        # best of 8 at 10^6: malloc's free lists take a few calls to settle there (see KEEP_FREED_MEMORY)
        repeat = 8 if n >= 10**6 else 3
        out[f"compile_{n}"], best, _ = compile_and_best(direct, r1, r2, tof, repeat=repeat)
        out[f"0rev_{n}"] = n / best
        out[f"faults_{n}"] = page_faults_per_call(direct, r1, r2, tof)
        if n >= 10**6:
            out[f"0rev_{n}_own_jit"] = n / time_jax(in_own_jit, r1, r2, tof, repeat=repeat)
            out[f"faults_{n}_own_jit"] = page_faults_per_call(in_own_jit, r1, r2, tof)
    r1, r2, tof = (put(x) for x in problems(10**5))
    one_branch = lambda a, b, t: hj.lambert_with_status(a, b, t, MU, revs=2, branch="right")
    found = int(np.count_nonzero(np.asarray(one_branch(r1, r2, tof * 4)[2])))  # only these count as solves
    out["2rev_100000"] = found / time_jax(one_branch, r1, r2, tof * 4)
    # every solution up to 2 revolutions (0, 1 left/right, 2 left/right), as pykep's multi_revs=2 call gives
    # them: rates count only the solutions that exist
    every = lambda a, b, t: hj.lambert_all(a, b, t, MU, max_revs=2)[2]
    compile_s, best, ok = compile_and_best(every, r1, r2, tof * 4)
    found = int(np.count_nonzero(np.asarray(ok)))
    out.update(all2_solutions_per_s=found / best, all2_found=found, all2_compile_s=compile_s)
    return out


def gradient_ratio():
    import jax
    import jax.numpy as jnp

    import homa_jax as hj

    r1, r2, tof = (jnp.asarray(x) for x in problems(10**5))

    def cost(a, b, t):
        v1, v2 = hj.lambert(a, b, t, MU)
        return jnp.sum(jnp.linalg.norm(v1, axis=-1) + jnp.linalg.norm(v2, axis=-1))

    fwd = jax.jit(cost)
    grad = jax.jit(jax.value_and_grad(cost, argnums=(0, 1, 2)))
    t_fwd, t_grad = float("inf"), float("inf")
    for _ in range(5):  # interleaved best-of, so that noise on this shared machine hits both alike
        t_fwd, t_grad = min(t_fwd, time_jax(fwd, r1, r2, tof, repeat=1)), min(t_grad, time_jax(grad, r1, r2, tof, repeat=1))
    return t_grad / t_fwd


def memory_per_size(sizes):
    import jax
    import jax.numpy as jnp

    import homa_jax as hj

    f = jax.jit(lambda a, b, t: hj.lambert(a, b, t, MU))
    out = {}
    for n in sizes:
        r1, r2, tof = (jnp.asarray(x) for x in problems(n))
        m = f.lower(r1, r2, tof).compile().memory_analysis()
        out[n] = (m.temp_size_in_bytes + m.output_size_in_bytes + m.argument_size_in_bytes) / n
    return out


def peer_rates(m=3000):
    r1, r2, tof = problems(m)
    # pykep gets Python lists: it converts them faster than numpy rows (4.1 against 5.2 us per call)
    l1, l2, lt = (a.tolist() for a in (r1, r2, tof))
    rates = {}
    try:
        import pykep as pk

        t = time.perf_counter()
        for i in range(m):
            pk.lambert_problem(r0=l1[i], r1=l2[i], tof=lt[i], mu=MU, cw=False, multi_revs=0)
        rates["pykep"] = m / (time.perf_counter() - t)
        t = time.perf_counter()
        found = 0
        for i in range(m):
            found += len(pk.lambert_problem(r0=l1[i], r1=l2[i], tof=4 * lt[i], mu=MU, cw=False, multi_revs=2).v0)
        seconds = time.perf_counter() - t
        rates["pykep_2rev_all"] = m / seconds
        rates.update(pykep_all2_solutions_per_s=found / seconds, pykep_all2_found_per_problem=found / m)
    except Exception as exc:
        rates["pykep_error"] = str(exc)
    try:
        from lamberthub import izzo2015

        k = 300
        izzo2015(MU, r1[0], r2[0], tof[0])  # numba compilation
        t = time.perf_counter()
        for i in range(k):
            izzo2015(MU, r1[i], r2[i], tof[i])
        rates["lamberthub"] = k / (time.perf_counter() - t)
    except Exception as exc:
        rates["lamberthub_error"] = str(exc)
    return rates


def main():
    if "--sharded-child" in sys.argv:
        import jax

        print(json.dumps({"devices": jax.device_count(), **homa_rates([10**6], sharded=True)}))
        return
    if "--allocator-child" in sys.argv:
        print(json.dumps(homa_rates([10**6])))
        return
    if "--peers-child" in sys.argv:
        print(json.dumps(peer_rates()), flush=True)  # in its own process: see `child_json`
        return
    from _common import child_json, machine

    print(f"machine: {machine()}")
    single = homa_rates([10**3, 10**5, 10**6])
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    sharded = child_json(__file__, "--sharded-child", env=env)  # {"error": ...} if it failed
    kept = child_json(__file__, "--allocator-child", env=dict(os.environ, **KEEP_FREED_MEMORY))
    peers = child_json(__file__, "--peers-child")
    ratio = gradient_ratio()
    mem = memory_per_size([10**3, 10**4, 10**5, 10**6])

    pk_rate = peers.get("pykep", float("nan"))
    print(f"\n{'case':64s} {'solves/s':>14s} {'vs pykep':>10s} {'compile (s)':>12s}")
    # (label, the run's rates, the rate's key, its compile time's key: None where not measured)
    rows = [("0-rev, batch 10^3", single, "0rev_1000", "compile_1000"),
            ("0-rev, batch 10^5", single, "0rev_100000", "compile_100000"),
            ("0-rev, batch 10^6", single, "0rev_1000000", "compile_1000000"),
            ("0-rev, batch 10^6, inside the caller's jax.jit", single, "0rev_1000000_own_jit", None),
            ("0-rev, batch 10^6, caller's jit, malloc keeping memory", kept, "0rev_1000000_own_jit", None),
            ("0-rev, batch 10^6, 2 host devices", sharded, "0rev_1000000", "compile_1000000")]
    for label, rates, key, compile_key in rows:
        if key in rates:  # a child's dict holds only "error" when it failed
            compile_s = rates.get(compile_key, float("nan"))
            print(f"{'homa_jax ' + label:64s} {rates[key]:14,.0f} {rates[key] / pk_rate:9.1f}x {compile_s:12.2f}")
    print(f"{'homa_jax 2-rev (one branch), batch 10^5, solutions found':64s} {single['2rev_100000']:14,.0f}")
    pk_all = peers.get("pykep_all2_solutions_per_s", float("nan"))
    print("\nevery solution up to 2 revolutions (4x the times of flight), solutions found per second:")
    print(f"{'homa_jax lambert_all(max_revs=2), batch 10^5':64s} {single['all2_solutions_per_s']:14,.0f} "
          f"{single['all2_solutions_per_s'] / pk_all:9.1f}x  ({single['all2_found'] / 10**5:.2f} per problem; "
          f"compilation {single['all2_compile_s']:.1f} s)")
    print(f"{'pykep multi_revs=2, Python loop':64s} {pk_all:14,.0f} {1.0:9.1f}x  "
          f"({peers.get('pykep_all2_found_per_problem', float('nan')):.2f} per problem)")
    if "2rev_100000" in sharded:
        print(f"{'homa_jax 2-rev, batch 10^5, 2 host devices':64s} {sharded['2rev_100000']:14,.0f}")
    for key in ("pykep", "pykep_2rev_all", "lamberthub"):
        if key in peers:
            print(f"{key + ' (Python loop)':64s} {peers[key]:14,.0f} {peers[key] / pk_rate:9.2f}x")
    faults = single.get("faults_1000000")
    if faults is not None:
        mb = lambda k: f"{k:,.0f} ({k * 4096 / 1e6:.0f} MB)"
        print(f"\npage faults per call at 10^6: {mb(faults)}; inside the caller's jax.jit: "
              f"{mb(single.get('faults_1000000_own_jit', float('nan')))}, with malloc keeping memory: "
              f"{mb(kept.get('faults_1000000_own_jit', float('nan')))}")
    print(f"reverse-mode gradient of sum(|v1|+|v2|) over forward, batch 10^5: {ratio:.2f}x")
    print("compiled memory per problem (bytes): " + ", ".join(f"10^{int(np.log10(n))}: {b:.0f}" for n, b in mem.items()))


if __name__ == "__main__":
    main()
