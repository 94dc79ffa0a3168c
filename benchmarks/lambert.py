"""Benchmark: homa_jax's batched Lambert solver against pykep's `lambert_problem` and lamberthub's izzo2015.

Run: python benchmarks/lambert.py
Zero-revolution solves per second for batches of 10^3, 10^5 and 10^6, 2-revolution solves, the same on
2 host devices (the batch sharded with jax.sharding; run in a subprocess because the device count is
fixed when JAX starts), reverse-mode gradient cost over the forward cost, and the compiled temporary
memory per batch size (linear growth expected). At 10^6 also the page faults per call and the rate with
glibc's malloc told to keep freed memory (`KEEP_FREED_MEMORY`, in a subprocess) and with the function
compiled to split its temporary memory (`SPLIT_HEAPS`): XLA allocates the buffers of each call afresh,
and the kernel's zeroing of their pages is a large part of a call there.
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


# glibc's malloc environment: never return freed memory to the kernel (no mmap for large blocks, no trimming,
# one arena shared by XLA's threads), so each call reuses the pages of the one before
KEEP_FREED_MEMORY = {"MALLOC_MMAP_MAX_": "0", "MALLOC_TRIM_THRESHOLD_": str(10**12), "MALLOC_ARENA_MAX": "1"}
# The same effect for one compiled function (and without changing the process's allocator): XLA splits
# the call's temporary memory into blocks of at most 4 MB (one combined block otherwise, 80 MB at 10^6),
# which malloc serves from memory it already holds instead of fresh pages
SPLIT_HEAPS = {"xla_multiheap_size_constraint_per_heap": 4_000_000}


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


def homa_rates(sizes, sharded=False, split_heaps=False):
    import jax
    import jax.numpy as jnp

    import homa_jax as hj

    out = {}
    f0 = jax.jit(lambda a, b, t: hj.lambert(a, b, t, MU))
    f2 = jax.jit(lambda a, b, t: hj.lambert(a, b, t, MU, revs=2, branch="right"))
    if sharded:
        from jax.sharding import NamedSharding, PartitionSpec as P

        mesh = jax.make_mesh((jax.device_count(),), ("batch",))
        put = lambda x: jax.device_put(x, NamedSharding(mesh, P("batch", *([None] * (x.ndim - 1)))))
    else:
        put = jnp.asarray
    for n in sizes:
        r1, r2, tof = (put(x) for x in problems(n))
        # best of 8 at 10^6: malloc's free lists take a few calls to settle there (see KEEP_FREED_MEMORY)
        out[f"0rev_{n}"] = n / time_jax(f0, r1, r2, tof, repeat=8 if n >= 10**6 else 3)
        out[f"faults_{n}"] = page_faults_per_call(f0, r1, r2, tof)
        if split_heaps and n >= 10**6:
            f_heaps = jax.jit(lambda a, b, t: hj.lambert(a, b, t, MU), compiler_options=SPLIT_HEAPS)
            out[f"0rev_{n}_heaps"] = n / time_jax(f_heaps, r1, r2, tof, repeat=8)
            out[f"faults_{n}_heaps"] = page_faults_per_call(f_heaps, r1, r2, tof)
    r1, r2, tof = (put(x) for x in problems(10**5))
    out["2rev_100000"] = 10**5 / time_jax(f2, r1, r2, tof * 4)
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
        for i in range(m):
            pk.lambert_problem(r0=l1[i], r1=l2[i], tof=4 * lt[i], mu=MU, cw=False, multi_revs=2)
        rates["pykep_2rev_all"] = m / (time.perf_counter() - t)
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
    single = homa_rates([10**3, 10**5, 10**6], split_heaps=True)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    sharded = child_json(__file__, "--sharded-child", env=env)  # {"error": ...} if it failed
    kept = child_json(__file__, "--allocator-child", env=dict(os.environ, **KEEP_FREED_MEMORY))
    peers = child_json(__file__, "--peers-child")
    ratio = gradient_ratio()
    mem = memory_per_size([10**3, 10**4, 10**5, 10**6])

    pk_rate = peers.get("pykep", float("nan"))
    print(f"\n{'case':46s} {'solves/s':>14s} {'vs pykep':>10s}")
    for key, label in [("0rev_1000", "homa_jax 0-rev, batch 10^3"), ("0rev_100000", "homa_jax 0-rev, batch 10^5"),
                       ("0rev_1000000", "homa_jax 0-rev, batch 10^6")]:
        print(f"{label:46s} {single[key]:14,.0f} {single[key] / pk_rate:9.1f}x")
    for label, rates, key in (("temporaries in 4 MB", single, "0rev_1000000_heaps"),
                              ("malloc keeps memory", kept, "0rev_1000000"), ("2 host devices", sharded, "0rev_1000000")):
        if key in rates:  # a child's dict holds only "error" when it failed
            label = f"homa_jax 0-rev, batch 10^6, {label}"
            print(f"{label:46s} {rates[key]:14,.0f} {rates[key] / pk_rate:9.1f}x")
    print(f"{'homa_jax 2-rev (one branch), batch 10^5':46s} {single['2rev_100000']:14,.0f} "
          f"{single['2rev_100000'] / peers.get('pykep_2rev_all', float('nan')):9.1f}x (vs pykep all 5 solutions)")
    if "2rev_100000" in sharded:
        print(f"{'homa_jax 2-rev, batch 10^5, 2 host devices':46s} {sharded['2rev_100000']:14,.0f}")
    for key in ("pykep", "pykep_2rev_all", "lamberthub"):
        if key in peers:
            print(f"{key + ' (Python loop)':46s} {peers[key]:14,.0f} {peers[key] / pk_rate:9.2f}x")
    faults = single.get("faults_1000000")
    if faults is not None:
        print(f"\npage faults per call at 10^6: {faults:,.0f} ({faults * 4096 / 1e6:.0f} MB of fresh pages); "
              f"with malloc keeping memory: {kept.get('faults_1000000', float('nan')):,.0f}; "
              f"temporaries in 4 MB: {single.get('faults_1000000_heaps', float('nan')):,.0f}")
    print(f"reverse-mode gradient of sum(|v1|+|v2|) over forward, batch 10^5: {ratio:.2f}x")
    print("compiled memory per problem (bytes): " + ", ".join(f"10^{int(np.log10(n))}: {b:.0f}" for n, b in mem.items()))


if __name__ == "__main__":
    main()
