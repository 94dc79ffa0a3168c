"""Helpers shared by the benchmarks: timing, machine description, peer loading in a subprocess-safe way."""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time

# Scripts run from this folder have it first on sys.path, where benchmarks/sgp4.py would shadow the sgp4
# package (which homa_jax imports). Every benchmark imports this module first; it takes the folder off.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE]


def child_json(*args, env=None):
    """Run `python *args` and return the last line of its output that is a JSON object, or
    {"error": the end of its stderr}. Peers run this way: pykep 3.0.1 aborts at interpreter exit after a
    few hundred calls, which must not take the benchmark's own process down."""
    child = subprocess.run([sys.executable, *map(str, args)], env=env, capture_output=True, text=True)
    lines = [line for line in child.stdout.splitlines() if line.startswith("{")]
    return json.loads(lines[-1]) if lines else {"error": child.stderr[-500:]}


def wall_times(fn, repeat=5):
    """The wall times (s) of `repeat` calls of fn(); fn must block until its result is ready."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return times


def best_of(fn, repeat=5):
    """Best wall time of `repeat` calls of fn() (s); fn must block until its result is ready."""
    return min(wall_times(fn, repeat))


def cpu_model() -> str:
    """The CPU's model name and widest vector unit (Linux), else the architecture: the machine behind
    this name is not always the same one (the Lambert rates of 2026-12-14 were twice those of the day
    before), so tables are comparable only where this matches."""
    try:
        with open("/proc/cpuinfo") as f:
            info = f.read()
        name = next(line.split(":", 1)[1].strip() for line in info.splitlines() if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or platform.machine()
    vectors = "AVX-512" if " avx512f" in info else "AVX2" if " avx2" in info else "no AVX2"
    return f"{name} ({platform.machine()}, {vectors})"


def machine() -> str:
    import jax

    return (f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"jax {jax.__version__} ({jax.default_backend()})")
