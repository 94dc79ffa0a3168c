"""How homa_jax compiles the calls made from Python, and keeps what it compiled.

Run eagerly, a core function goes operation by operation (a Kepler step or one Lambert transfer takes a
quarter to half a second that way, against well under a millisecond compiled). `compiled_call` runs it
as one jitted program when called from Python, and inline when called under a trace (the caller's jit,
grad or vmap), where the caller's compilation decides. With `core_ndims`, the batch is flattened and
padded (`fine_bucket`), so that a new batch size reuses one of a few compiled programs; `clear` forgets
those programs. `stored_program` keeps a traced program on disk beside JAX's persistent compilation
cache, `quick_compile_options` are XLA's options for a quicker compilation of a gradient loop, and
`on_threads` runs independent parts of a batch side by side on the cores.
"""
from __future__ import annotations

import hashlib
import os
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache, partial
from importlib import metadata
from pathlib import Path

import jax
import jax.extend.core
import numpy as np

from ._array import is_concrete

_EVAL_TRACE = type(jax.extend.core.find_top_trace(()))  # the trace in effect outside jit, grad, vmap...


def under_trace(*arrays) -> bool:
    """True under the caller's jit, grad or vmap. A jit with constant arguments is a trace with no tracer
    among them, hence the look at the trace in effect."""
    return not (isinstance(jax.extend.core.find_top_trace(()), _EVAL_TRACE) and is_concrete(*arrays))


@lru_cache(maxsize=None)
def _program(fn, static: tuple, options: tuple | None):
    return jax.jit(partial(fn, **dict(static)), compiler_options=dict(options) if options else None)


def clear() -> None:
    """Forget the programs compiled for calls from Python (`compiled_call`), releasing their memory: the
    next call of each compiles it again, from JAX's persistent compilation cache where that is on."""
    _program.cache_clear()


CHEAP_CHUNK = 4096  # lanes per call of a cheap elementwise program (`compiled_call(chunk=...)`)


def bucket(n: int) -> int:
    """The padded batch size of n lanes: the next power of two."""
    return 1 << max(n - 1, 0).bit_length()


def pad_lanes(a, lanes: int) -> np.ndarray:
    """a (n, ...) padded to `lanes` rows with copies of its last row (a real lane: no NaN, no special case)."""
    a = np.asarray(a)
    return np.concatenate([a, np.repeat(a[-1:], lanes - len(a), axis=0)]) if lanes > len(a) else a


def host_array(shape: tuple, dtype) -> np.ndarray:
    """An uninitialised NumPy array on 64-byte bounds, which `jax.device_put` takes as it is on the CPU (NumPy's
    own large arrays sit on 16-byte bounds, and a copy of a large result costs as much as computing it)."""
    dtype = np.dtype(dtype)
    nbytes = int(np.prod(shape)) * dtype.itemsize
    raw = np.empty(nbytes + 64, np.uint8)
    start = -raw.ctypes.data % 64
    return raw[start:start + nbytes].view(dtype).reshape(shape)


def fine_bucket(n: int) -> int:
    """A padded batch size for work that grows with the lanes: the next of 1, 1.25, 1.5, 1.75 times a power
    of two (at most 25 % of lanes wasted, four shapes an octave), a power of two up to 32. Every size from
    32 up is a multiple of 8, so that no lane falls in a loop's scalar remainder, whose rounding differs."""
    if n <= 32:
        return bucket(n)
    p = 1 << (n.bit_length() - 1)
    return next(p * k // 4 for k in (4, 5, 6, 7, 8) if p * k // 4 >= n)


def compiled_call(fn, *arrays, core_ndims: tuple | None = None, compiler_options: dict | None = None,
                  chunk: int | None = None, **static):
    """fn(*arrays, **static), compiled once per static arguments (and per padded shape) from Python.

    core_ndims, one per array (e.g. (1, 0) for a state (..., 6) and a time (...)), turns on padding: the
    arrays are broadcast over their leading (batch) axes, flattened to n lanes and padded to `fine_bucket(n)`
    with copies of the last lane; arrays without batch axes pass as they are. Outputs must have the
    padded lanes as their leading axis; they come back cut and reshaped to the batch. With `chunk`, the
    lanes are padded to a multiple of it instead and go through one program of `chunk` lanes, chunk by
    chunk: a single compilation for any batch, for functions cheap enough that padding costs nothing.
    compiler_options apply to the top-level program only (JAX refuses them on a nested jit)."""
    if under_trace(*arrays):
        return fn(*arrays, **static)
    options = tuple(sorted(compiler_options.items())) if compiler_options else None
    program = _program(fn, tuple(sorted(static.items())), options)
    if core_ndims is None:
        return program(*arrays)
    arrays = [np.asarray(a) for a in arrays]
    for i, (a, c) in enumerate(zip(arrays, core_ndims)):
        if a.ndim < c:
            raise ValueError(f"argument {i + 1} of {fn.__name__} must have at least {c} axis, got shape {a.shape}")
    batch = np.broadcast_shapes(*(a.shape[: a.ndim - c] for a, c in zip(arrays, core_ndims)))
    n = int(np.prod(batch))
    if not batch or n == 0:
        return program(*arrays)
    lanes = fine_bucket(n) if chunk is None else -(-n // chunk) * chunk
    padded, batched = [], []
    for a, c in zip(arrays, core_ndims):
        batched.append(a.ndim > c)
        if a.ndim == c:
            padded.append(a)
            continue
        flat = np.broadcast_to(a, batch + a.shape[a.ndim - c:]).reshape((n,) + a.shape[a.ndim - c:])
        padded.append(pad_lanes(flat, lanes))
    if chunk is not None:
        parts = [program(*(a[i : i + chunk] if b else a for a, b in zip(padded, batched)))
                 for i in range(0, lanes, chunk)]
        out = jax.tree_util.tree_map(lambda *ys: np.concatenate([np.asarray(y) for y in ys]), *parts)
    else:
        out = program(*padded)
    if lanes == n and batch == (n,) and chunk is None:
        return out
    # cut on the host (slicing a device array would compile a program for every n), back in one transfer
    leaves, tree = jax.tree_util.tree_flatten(out)
    cut = jax.device_put([np.asarray(y)[:n].reshape(batch + y.shape[1:]) for y in leaves])
    return jax.tree_util.tree_unflatten(tree, cut)


@lru_cache(maxsize=1)
def _code_digest() -> str:
    """A digest of this package's source and of the libraries traced with it: what a stored program depends on."""
    h = hashlib.sha256()
    for name in ("jax", "jaxlib", "optax", "diffrax", "equinox"):
        try:
            h.update(f"{name} {metadata.version(name)}".encode())
        except metadata.PackageNotFoundError:
            pass
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        h.update(path.read_bytes())
    return h.hexdigest()


def _cpu_options(options: dict) -> dict | None:
    """options where XLA on the CPU takes them; None on other backends, or where this XLA lacks them."""
    if jax.default_backend() != "cpu":
        return None
    try:
        jax.jit(lambda: 0.0).lower().compile(compiler_options=options)
    except Exception:  # jaxlib's XlaRuntimeError: "No such compile option"
        return None
    return options


@lru_cache(maxsize=None)
def quick_compile_options() -> dict | None:
    """XLA options that compile a gradient refinement (a loop of small vector steps) in about two thirds of
    the default's time, for a program that runs as fast: the older code generator of fused loops on the CPU,
    and LLVM's lighter optimisation level. None on other backends, or where this XLA lacks the options."""
    return _cpu_options({"xla_cpu_use_fusion_emitters": False, "xla_backend_optimization_level": 1})


@lru_cache(maxsize=None)
def wide_vector_options() -> dict | None:
    """XLA options for programs that step rows of lanes in a loop (fixed-step flights of a population):
    LLVM may use the CPU's widest vectors (512 bits with AVX-512) where XLA's default stops at 256. None on
    other backends, or where this XLA lacks the option."""
    return _cpu_options({"xla_cpu_prefer_vector_width": 512})


class _CompilingProgram:
    """A program compiled on a background thread (XLA releases the GIL), so that the caller goes on tracing
    or running other programs meanwhile; the first call waits for it."""

    def __init__(self, lowered, options: dict | None = None):
        self._future = _COMPILER.submit(lowered.compile, options)

    def __call__(self, *args):
        return self._future.result()(*args)


_COMPILER = ThreadPoolExecutor(2, thread_name_prefix="homa_jax_compile")


def stored_program(fn, name: str, key: str, *specs, folder: str | Path | None = None,
                   compiler_options: dict | None = None):
    """jax.jit(fn) compiled for arguments shaped as `specs` (jax.ShapeDtypeStruct) on a background thread,
    and kept on disk when JAX's persistent compilation cache is on: the traced and lowered program is
    serialized (jax.export) into that folder (or `folder`), so that a later process skips tracing and
    lowering, and its XLA compilation is a cache hit. `key` must name everything fn closes over; the
    package's source and the versions of JAX, optax, diffrax and equinox are added to it.
    compiler_options: XLA's (e.g. `quick_compile_options()`)."""
    folder = folder or jax.config.jax_compilation_cache_dir
    if not folder:
        return _CompilingProgram(jax.jit(fn).lower(*specs), compiler_options)
    digest = hashlib.sha256(f"{key} {specs} {jax.default_backend()} {_code_digest()}".encode()).hexdigest()[:40]
    path = Path(folder) / "homa_jax_programs" / f"{name}-{digest}.bin"
    try:
        exported = jax.export.deserialize(path.read_bytes())
    except Exception:  # absent, unreadable or damaged: trace it again
        exported = jax.export.export(jax.jit(fn))(*specs)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_bytes(exported.serialize())
            tmp.replace(path)
        except OSError:  # a read-only cache: run without storing
            pass
    return _CompilingProgram(jax.jit(exported.call).lower(*specs), compiler_options)


_POOLS: dict[int, ThreadPoolExecutor] = {}


def cores() -> int:
    """The cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def on_threads(fn, tasks: list, threads: int | None = None) -> list:
    """[fn(task) for task in tasks], on `threads` threads (default: one per core). XLA runs one compiled
    CPU program on one core, so independent parts of a batch go side by side this way."""
    threads = cores() if threads is None else threads
    if threads == 1 or len(tasks) <= 1:
        return [fn(task) for task in tasks]
    pool = _POOLS.setdefault(threads, ThreadPoolExecutor(threads, thread_name_prefix="homa_jax"))
    return list(pool.map(fn, tasks))
