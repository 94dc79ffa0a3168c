"""Helpers shared by the benchmarks: timing, machine description, peer loading in a subprocess-safe way."""
from __future__ import annotations

import os
import platform
import time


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
