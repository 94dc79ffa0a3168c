"""Helpers shared by the benchmarks: timing, machine description, peer loading in a subprocess-safe way."""
from __future__ import annotations

import os
import platform
import sys
import time

# Scripts run from this folder have it first on sys.path, where benchmarks/sgp4.py would shadow the sgp4
# package (which homa_jax imports). Every benchmark imports this module first; it takes the folder off.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE]


def best_of(fn, repeat=5):
    """Best wall time of `repeat` calls of fn() (s); fn must block until its result is ready."""
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def machine() -> str:
    import jax

    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"jax {jax.__version__} ({jax.default_backend()})")
