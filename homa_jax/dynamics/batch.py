"""Batched propagation of whole populations: fixed steps (RK8, Adams or Stormer-Cowell) over one array.

Adaptive solvers under `vmap` run every lane as long as the slowest one (a near-radial orbit in the
batch made diffrax's adaptive vmap hit max_steps and drag all lanes with it). Here the population is
one array and every step advances every lane with the same step: the cost is the same for any mix of
orbits, each force evaluation is one vectorised call, and XLA fuses the stages over the population.
A step per lane (`step_s` of shape (N,)) puts the lanes in a few classes of steps, each such an array:
a GEO lane then takes a twentieth of a LEO lane's steps.
The scheme is Dormand & Prince's 8th-order method (the tableau of `diffrax.Dopri8`, 13 evaluations per
step), whose error over a day of LEO motion stays under 1 mm at 100 s steps (benchmarks/propagation.py).

`scheme="adams10"` is the faster alternative for smooth orbits: Adams-Bashforth-Moulton of order 10 in
PECE mode (two force evaluations per step instead of 13), its nine back values started by RK8 steps taken
backwards from t = 0 (so that outputs fall on the same grid as RK8's). Multistep methods have a small
stability region: keep step_s below about 1/100 of the shortest orbital period in the batch (45 s in LEO
gives about 1 mm after a day and 40 s 0.3 mm, benchmarks/propagation.py). A lane whose backward start goes
non-finite or below `min_radius_km` (just risen from the surface, say) is flown by RK8 instead, at the same
step, where the batch is called from Python; under the caller's jit it is flagged NON_FINITE at t = 0.

`scheme="stormer12"` is faster still where the acceleration depends on the position alone (gravity, third
bodies, SRP; no drag, relativity or user terms): the Stormer-Cowell method of order 12 in PECE mode, which
integrates r'' = a(t, r) as it stands instead of the first-order system, on the pair (r, r - r(t - h)) and
a ring of twelve back values of a (half of Adams' history per value), started the same way. Velocities are
rebuilt from that history at the outputs alone. Its stability bounds the step too: about 1/80 of the
shortest period (72 s in LEO gives about 0.6 mm after a day, benchmarks/propagation.py).

Events stop a lane, not the batch: a lane whose radius drops below `min_radius_km` (default: the
body's equatorial radius, i.e. impact) is frozen at its last state above it, with status IMPACT and
the event time interpolated linearly in radius between the two steps; a lane whose state stops being
finite is frozen with status NON_FINITE. Frozen lanes keep their last valid state in the outputs; a batch
(or part) whose lanes have all stopped stops stepping.
Fixed steps do not adapt to perigee passes: choose `step_s` for the most eccentric orbit of the batch
(about 1/100 of its perigee-crossing time scale; `hj.propagate` is the adaptive alternative).

Called from Python, the batch is padded with copies of its last lane to one of four sizes an octave, so
that batch sizes share a few compiled programs, and a large batch runs as parts of equal size, each a call
of the same program, on one thread per core (`threads=`): the parts depend on the batch size (and the step
classes) and the machine's cores alone, so the result is the same for any number of threads. Under the
caller's jit, grad or vmap the batch is one program of the caller's shapes.

Derivatives with respect to states0 and params, in forward and reverse mode (`jax.jacfwd`, `jax.grad`): a lane
depends on its own inputs alone, so one forward sweep per component of a lane's inputs (6, and one per
differentiated parameter) gives every lane's Jacobian at once, and a gradient or a tangent of the whole
batch is a product with those (the stepping loops, whose trip counts are traced, are never run backwards).
The model's tables (a field's coefficients, say), shared by every lane, take forward mode only.
"""
from __future__ import annotations

from fractions import Fraction
from functools import lru_cache, partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.custom_derivatives import SymbolicZero
from jaxtyping import ArrayLike, Float

from .._array import f64
from ..compiled import cores, fine_bucket, host_array, on_threads, pad_lanes, under_trace, wide_vector_options
from ..status import STATUS_NAMES as STATUS_NAMES, Status, lanes_text, strict_check
from .forces import ForceModel, rows_acceleration, rows_vector_field
from .rk8 import rk8_step, rk8_step_unrolled

OK, IMPACT, NON_FINITE = int(Status.OK), int(Status.IMPACT), int(Status.NON_FINITE)

ADAMS_ORDER, STORMER_ORDER = 10, 12


def _lagrange_weights(nodes, moment) -> list[float]:
    """Quadrature weights for f at `nodes` (units of the step): int kernel(s) L_j(s) ds for each node's
    Lagrange basis polynomial L_j, from the kernel's exact moments int kernel(s) s^n ds = moment(n)."""
    weights = []
    for j, sj in enumerate(nodes):
        poly = [Fraction(1)]  # coefficients of s^0, s^1, ... of L_j
        for i, si in enumerate(nodes):
            if i != j:
                d = Fraction(sj - si)
                poly = [a + b for a, b in zip([Fraction(0)] + [c / d for c in poly], [-si * c / d for c in poly] + [0])]
        weights.append(float(sum(c * moment(n) for n, c in enumerate(poly))))
    return weights


def _adams_weights(k: int):
    """Adams-Bashforth (k steps) and Adams-Moulton (k nodes with the new point) weights: int_0^1 over the
    nodes s = 0, -1, ... and s = 1, 0, -1, ..."""
    step = lambda n: Fraction(1, n + 1)
    return _lagrange_weights([-j for j in range(k)], step), _lagrange_weights([1] + [-j for j in range(k - 1)], step)


def _stormer_weights(k: int):
    """Stormer (explicit, nodes s = 0, -1, ...) and Cowell (implicit, s = 1, 0, -1, ...) weights of
    r(t + h) - 2 r(t) + r(t - h) = h^2 int_-1^1 (1 - |s|) a(t + s h) ds, and the weights of the velocity
    v(t) = (r(t) - r(t - h)) / h + h int_-1^0 (1 + s) a(t + s h) ds on s = 0, -1, ..."""
    second = lambda n: Fraction(2, (n + 1) * (n + 2)) if n % 2 == 0 else Fraction(0)
    velocity = lambda n: Fraction((-1) ** n, (n + 1) * (n + 2))
    back, ahead = [-j for j in range(k)], [1] + [-j for j in range(k - 1)]
    return _lagrange_weights(back, second), _lagrange_weights(ahead, second), _lagrange_weights(back, velocity)


SCHEMES = ("rk8", "adams10", "stormer12")


class BatchResult(NamedTuple):
    t_s: jax.Array           # (K,) output times
    states: jax.Array        # (N, K, 6) km, km/s
    status: jax.Array        # (N,) Status: OK, IMPACT or NON_FINITE
    event_t_s: jax.Array     # (N,) time of the event (inf where none)


def propagate_batch(states0: Float[ArrayLike, "N 6"], duration_s: float, model: ForceModel | None = None, *,
                    step_s: float | Float[ArrayLike, "N"] = 60.0, save_every: int = 1,
                    min_radius_km: float | None = None, params: dict | None = None, scheme: str = "rk8",
                    strict: bool = False, threads: int | None = None) -> BatchResult:
    """Propagate a population for duration_s with fixed steps, all lanes in one array.

    Args:
        states0: GCRF states [r, v] (km, km/s) at the model's epoch.
        duration_s: span (s), rounded up to whole steps (the last one shortened to end on it).
        model: a `ForceModel` (default: two-body about the Earth).
        step_s: the step (s), or the longest step each lane may take (N,): a mixed population (LEO to GEO,
            say) then runs in classes of lanes, each class a whole number of equal steps between outputs,
            enough for every lane in it (lanes of similar steps share a class, chosen for the least work);
            the classes share one compiled program.
        save_every: steps between outputs (steps of the longest step_s where steps are per lane).
        min_radius_km: radius below which a lane stops with status IMPACT (default: the body's radius).
        params: traced surface parameters as in `hj.propagate`, a scalar or (N,) each (one ballistic
            coefficient per lane, say); the batch is differentiable with respect to them and to states0,
            in forward and reverse mode (with respect to the model's tables, forward mode only).
        scheme: "rk8" (self-starting, any step), "adams10" (two force evaluations per step, faster at LEO
            accuracies) or "stormer12" (two evaluations per longer step, for accelerations of the position
            alone); mind the multistep schemes' step limits, see the module docstring and BENCHMARKS.md.
        strict: a lane that stops early (impact, non-finite state) is an error instead of a status.
        threads: threads that run the parts of a large batch called from Python (default: one per core
            this process may use). The parts depend on the batch size (and the step classes) and the cores
            this process may use alone, so the result is the same, bit for bit, for any number of threads.

    Returns:
        A `BatchResult`: output times t_s, states (N, outputs, 6), a `Status` per lane and the time of its
        event (inf where none).

    Raises:
        ValueError: states0 not (N, 6), a non-positive duration or step, an unknown scheme, "stormer12" for a
            model with velocity-dependent terms; with strict=True also a lane that stopped early, naming the
            lanes and their status (from Python). Under jit, strict=True is a `jax.experimental.checkify` check.
    """
    model = ForceModel() if model is None else model
    y0 = f64(states0) if under_trace(states0) else np.asarray(states0, dtype=np.float64)  # NumPy from Python
    if y0.ndim != 2 or y0.shape[-1] != 6:
        raise ValueError(f"states0 must have shape (N, 6), got {y0.shape}")
    steps = np.asarray(step_s, dtype=float)
    if steps.ndim not in (0, 1) or (steps.ndim == 1 and steps.shape != y0.shape[:1]):
        raise ValueError(f"step_s must be a number or one per lane ({y0.shape[0]},), got shape {steps.shape}")
    if not duration_s > 0 or not np.all(steps > 0) or not np.all(np.isfinite(steps)):
        raise ValueError(f"duration_s and step_s must be positive and finite, got {duration_s}, {step_s}")
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
    if scheme == "stormer12" and (model.drag is not None or model.relativity or model.extra):
        raise ValueError("scheme='stormer12' needs accelerations of the position alone; this model has drag, "
                         "relativity or extra terms (use 'adams10' or 'rk8')")
    if threads is not None and not (isinstance(threads, int) and threads >= 1):
        raise ValueError(f"threads must be a positive integer or None, got {threads!r}")
    if not (isinstance(save_every, int) and save_every >= 1):
        raise ValueError(f"save_every must be a positive integer, got {save_every}")
    n = y0.shape[0]
    n_steps = _whole_steps(duration_s, float(steps.max()) if steps.size else duration_s, save_every)
    n_out = n_steps // save_every
    if steps.ndim == 0 or n == 0:
        per_output = np.full(n, save_every)
    else:  # each lane's class: its steps per output, shared with lanes of similar steps
        per_output = _step_classes(duration_s / n_out, steps, scheme)
    r_min = model.central.radius if min_radius_km is None else float(min_radius_km)
    params = model.params_per_lane(params, y0.shape[:1])
    # keyed by the model's static part: a model that differs only in its tables (its epoch) reuses the program
    key = (jax.tree_util.tree_structure(model), n_out, r_min, scheme)
    classes = [(np.float64(duration_s / (n_out * c)), np.int32(c), np.flatnonzero(per_output == c))
               for c in map(int, np.unique(per_output))]
    if under_trace(y0, params) or n == 0:  # inside the caller's jit, grad or vmap: their shapes decide
        classes = classes or [(duration_s / n_steps, save_every, per_output)]
        out = _run_classes_traced(_compiled(*key), model, classes, y0, params, n)
    else:  # a program of its own, where XLA takes compiler options
        out = _run_parts(_compiled(*key, wide=True), model, classes, y0, params, n, threads, scheme)
        if scheme != "rk8":
            out = _failed_starts_by_rk8(out, _compiled(*key[:3], "rk8", wide=True), model, classes, y0, params,
                                        n, threads, r_min)
        out = BatchResult(*jax.device_put(tuple(out)))  # joined on the host, back in one transfer
    if strict:
        strict_check(out.status != OK, lambda bad: _stopped_early(np.asarray(out.status), bad))
    return out


# From Python, a batch runs as parts of equal (padded) size, each one call of the same compiled program, side
# by side in threads (XLA runs one such program on one core): about a part per PART_LANES[scheme] lanes (rk8's
# thirteen stages outgrow a core's cache sooner), but at least one per core while each keeps MIN_PART_LANES
# (a step's fixed cost weighs on small parts), at most MAX_PARTS.
PART_LANES, MIN_PART_LANES, MAX_PARTS = {"rk8": 256, "adams10": 512, "stormer12": 512}, 256, 16
# a step's fixed cost (launching its kernels) in lanes' worth of arithmetic, per part
STEP_COST_LANES = 128


def _part_size(lanes: int) -> int:
    """The padded size of a part of `lanes` lanes: `fine_bucket`, and 16 lanes more for a multiple of 256 from 512
    up, whose rows (a multiple of 2 KiB) fall on the same cache sets and run 10-60 % slower."""
    size = fine_bucket(lanes)
    return size + 16 if size >= 512 and size % 256 == 0 else size


@lru_cache(maxsize=4096)
def _part_plan(lanes: int, scheme: str, cores: int) -> tuple[int, int]:
    """(lanes per part, work per step) of a batch (or step class) of `lanes` lanes on `cores` cores: of the
    part counts from the least above to twice it, the one whose padded parts (and their fixed costs) do the
    least work per step, the fewest of equals."""
    least = min(MAX_PARTS, max(lanes // PART_LANES[scheme], min(cores, lanes // MIN_PART_LANES), 1))
    work = lambda size: -(-lanes // size) * (size + STEP_COST_LANES)
    size = min((_part_size(-(-lanes // parts)) for parts in range(least, min(MAX_PARTS, 2 * least) + 1)),
               key=lambda size: (work(size), -size))
    return size, work(size)


def _run_parts(run, model, classes, y0, params, n: int, threads: int | None, scheme: str) -> BatchResult:
    """run on n lanes from Python: each step class [(h, substeps, lanes)] split into parts by `_part_plan`, each
    padded with copies of the class's last lane (so that batch sizes share a few compiled programs and a
    lane's arithmetic never depends on its place or on the threads); every part of every class on
    `threads` threads, joined on the host (NumPy arrays, unless one part holds the whole batch) and cut to
    n lanes."""
    y0, params = np.asarray(y0), {k: np.asarray(v) for k, v in params.items()}
    counts, substeps = [len(lanes) for _, _, lanes in classes], [int(s) for _, s, _ in classes]
    sizes, work = zip(*(_part_plan(c, scheme, cores()) for c in counts))
    sizes, work = list(sizes), [w * s for w, s in zip(work, substeps)]
    padded_to = lambda c, size: -(-c // size) * size
    # the part size of the class with the most work also for the classes it pads by little (at most a tenth
    # more work in all): fewer programs to compile
    common, budget = sizes[int(np.argmax(work))], 0.1 * sum(work)
    extra = [(padded_to(c, common) - padded_to(c, size)) * s for c, size, s in zip(counts, sizes, substeps)]
    for k in np.argsort(extra, kind="stable"):
        if extra[k] <= budget:
            sizes[k], budget = common, budget - extra[k]
    parts = []  # (h, substeps, lanes of the part, how many of them are real)
    for size, (h, substeps, lanes) in zip(sizes, classes):
        padded = pad_lanes(lanes, padded_to(len(lanes), size))
        parts += [(h, substeps, padded[i:i + size], min(size, len(lanes) - i)) for i in range(0, len(padded), size)]

    def part(task):
        h, substeps, lanes, _ = task
        return jax.block_until_ready(run(y0[lanes], {k: v[lanes] for k, v in params.items()}, h, substeps, model))
    outs = on_threads(part, parts, threads)
    if len(parts) == 1 and np.array_equal(parts[0][2][:n], np.arange(n)):  # the batch in order: nothing to join
        out = outs[0]
        return out if parts[0][3] == len(parts[0][2]) else BatchResult(out.t_s, *(np.asarray(a)[:n] for a in out[1:]))
    # joined on the host: slicing a device array would compile a program for every n
    joined = [host_array((n,) + outs[0][k].shape[1:], outs[0][k].dtype) for k in range(1, 4)]
    for (_, _, lanes, real), out in zip(parts, outs):
        for a, b in zip(joined, out[1:]):
            a[lanes[:real]] = np.asarray(b)[:real]
    return BatchResult(outs[0].t_s, *joined)


def _failed_starts_by_rk8(out, rk8, model, classes, y0, params, n: int, threads, r_min: float) -> BatchResult:
    """out with the lanes whose multistep start failed (NON_FINITE at t = 0 from a finite state above r_min:
    the start backwards in time went below r_min, as on a lane that has just risen from the surface) flown
    again by RK8, with their own step classes."""
    status, event_t = np.asarray(out.status), np.asarray(out.event_t_s)
    failed = (status == NON_FINITE) & (event_t == 0.0)
    if failed.any():
        failed &= np.all(np.isfinite(y0), axis=1) & (np.linalg.norm(y0[:, :3], axis=1) >= r_min)
    if not failed.any():
        return out
    again = _run_parts(rk8, model, [(h, s, lanes[failed[lanes]]) for h, s, lanes in classes if failed[lanes].any()],
                       y0, params, n, threads, "rk8")
    joined = [host_array(np.shape(a), a.dtype) for a in out[1:]]
    for a, b, c in zip(joined, out[1:], again[1:]):
        a[:] = np.asarray(b)
        a[failed] = np.asarray(c)[failed]
    return BatchResult(out.t_s, *joined)


def _run_classes_traced(run, model, classes, y0, params, n: int) -> BatchResult:
    """run under the caller's trace: one call per step class, its lanes gathered and scattered back;
    differentiated lane by lane (`_by_lanes`)."""
    def by_classes(y0, params, model):
        if len(classes) == 1:
            h, substeps, _ = classes[0]
            return run(y0, params, h, substeps, model)
        outs = [(lanes, run(y0[lanes], {k: v[lanes] for k, v in params.items()}, h, substeps, model))
                for h, substeps, lanes in classes]
        joined = [jnp.zeros((n,) + outs[0][1][k].shape[1:], outs[0][1][k].dtype) for k in range(1, 4)]
        for lanes, out in outs:
            joined = [a.at[lanes].set(b) for a, b in zip(joined, out[1:])]
        return BatchResult(outs[0][1].t_s, *joined)
    return _by_lanes(by_classes, y0, params, model)


@partial(jax.custom_jvp, nondiff_argnums=(0,))
def _by_lanes(fn, y0, params, model) -> BatchResult:
    """fn(y0, params, model), a batch whose lane i depends on y0[i] and params[k][i] alone, differentiated
    from each lane's Jacobian (see the module's docstring)."""
    return fn(y0, params, model)


def _by_lanes_jvp(fn, primals, tangents):
    (y0, params, model), (dy0, dparams, dmodel) = primals, tangents
    is_zero = lambda t: isinstance(t, SymbolicZero)
    along_model = None  # JAX asks for this rule only where some tangent is not zero
    if not all(map(is_zero, jax.tree_util.tree_leaves(dmodel, is_leaf=is_zero))):
        # the model's tables are shared by every lane: their tangent goes through the loops as it is (forward
        # mode only; reverse mode with respect to them stops at the loops)
        dmodel = jax.tree_util.tree_map(lambda t, m: jnp.zeros_like(m) if is_zero(t) else t, dmodel, model,
                                        is_leaf=is_zero)
        out, along_model = jax.jvp(lambda m: fn(y0, params, m), (model,), (dmodel,))
    zero_params = {k: jnp.zeros_like(v) for k, v in params.items()}
    basis, along = [], []  # per-lane input directions, and each tangent's component along them (N,)
    if not is_zero(dy0):
        basis += [(jnp.zeros_like(y0).at[:, k].set(1.0), zero_params) for k in range(6)]
        along += [dy0[:, k] for k in range(6)]
    for k, dv in dparams.items():
        if not is_zero(dv):
            basis.append((jnp.zeros_like(y0), {**zero_params, k: jnp.ones_like(params[k])}))
            along.append(dv)
    if basis:
        directions = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *basis)
        out, jac = jax.vmap(lambda d: jax.jvp(lambda y, p: fn(y, p, model), (y0, params), d),
                            out_axes=(None, 0))(directions)
        c = jnp.stack(along)
        states_t, event_t = (jnp.einsum("dn...,dn->n...", j, c) for j in (jac.states, jac.event_t_s))
    else:  # the model's tangent alone
        states_t, event_t = jnp.zeros_like(out.states), jnp.zeros_like(out.event_t_s)
    if along_model is not None:
        states_t, event_t = states_t + along_model.states, event_t + along_model.event_t_s
    return out, BatchResult(jnp.zeros_like(out.t_s), states_t, np.zeros(out.status.shape, jax.dtypes.float0),
                            event_t)


_by_lanes.defjvp(_by_lanes_jvp, symbolic_zeros=True)


def _whole_steps(duration_s: float, step_s: float, save_every: int) -> int:
    """The fewest steps of at most step_s over the span, rounded up to a multiple of save_every."""
    return int(np.ceil(np.ceil(duration_s / step_s - 1e-9) / save_every)) * save_every


def _step_classes(interval_s: float, steps: np.ndarray, scheme: str) -> np.ndarray:
    """Each lane's steps per output interval for per-lane steps: at least enough for its own step, and shared
    with lanes of neighbouring needs in the classes of least work (each class's steps times the work per step
    of its parts, `_part_plan` on one core, so that the classes are the same on any machine). Lanes are
    grouped 16 needs an octave before classes are formed: a class takes the most that any of its lanes needs."""
    need = np.maximum(np.ceil(interval_s / steps - 1e-9), 1).astype(np.int64)
    grain = 1 << np.maximum(np.frexp(need)[1] - 5, 0)  # needs up to 32 each a group of their own
    _, group, lanes = np.unique(-(-need // grain) * grain, return_inverse=True, return_counts=True)
    top = np.zeros(len(lanes), np.int64)
    np.maximum.at(top, group, need)  # each group's greatest need
    below = np.concatenate([[0], np.cumsum(lanes)])  # lanes in the groups below each
    # least[j]: the least work of groups 0..j-1 in classes; first[j]: the first group of the class that ends at j
    least, first = np.zeros(len(top) + 1), np.zeros(len(top), int)
    for j in range(len(top)):  # a class of groups i..j takes top[j] steps
        per_step = [_part_plan(int(lanes_in), scheme, 1)[1] for lanes_in in below[j + 1] - below[:j + 1]]
        work = least[:j + 1] + top[j] * np.array(per_step)
        first[j] = np.argmin(work)
        least[j + 1] = work[first[j]]
    shared, j = np.empty_like(top), len(top) - 1
    while j >= 0:
        shared[first[j]:j + 1], j = top[j], first[j] - 1
    return shared[group]


def _stopped_early(status, bad):
    """strict=True's message: how many lanes stopped early, by status, naming them."""
    by_status = "; ".join(f"{Status(code).label} ({lanes_text(status == code)})" for code in np.unique(status[bad]))
    return f"{bad.sum()} of {bad.size} lanes stopped early: {by_status}"


@lru_cache(maxsize=64)
def _compiled(structure, n_out, r_min, scheme, wide=False):
    """run(y0, params, h, substeps, model): n_out outputs every `substeps` steps of h (both traced: step
    classes and spans share the program); wide: with `wide_vector_options()`, for calls from Python only
    (JAX refuses compiler options on a nested jit)."""
    rows = rows_acceleration(jax.tree_util.tree_unflatten(structure, [None] * structure.num_leaves))
    # rows: the population as 6 rows (6, N) for the fast path; otherwise the usual (N, 6)
    lanes_last = rows is not None
    fast = rows_vector_field(rows) if lanes_last else None
    # a cheap field compiles fast written out and runs fastest so; a full model's stages go in a loop
    rk8 = rk8_step_unrolled if lanes_last else rk8_step
    adams, stormer = scheme == "adams10", scheme == "stormer12"
    if stormer:  # the state between outputs is the pair (r, r - r(t - h)), the history a ring of a
        back = STORMER_ORDER
        first, second, vel = _stormer_weights(back)
    else:  # the history is a ring of f
        back = ADAMS_ORDER
        first, second = _adams_weights(back)
    c0 = second[0]
    weights = np.stack([first, second[1:] + [0.0]])  # predictor and corrector, newest first
    # for step i, w[..., age of slot k] in column k (the slot of age j is i - 1 - j mod K): a table by i mod K,
    # sliced whole each step, where XLA's fast small matrix product takes it
    by_phase_of = lambda w: jnp.asarray(np.stack([np.asarray(w)[..., (p - 1 - np.arange(back)) % back]
                                                  for p in range(back)]))
    with jax.ensure_compile_time_eval():  # constants, not the tracers of a caller's jit that builds this first
        by_phase = by_phase_of(weights)
        if stormer:
            vel_by_phase, vel = by_phase_of(vel), jnp.asarray(vel)
    split = 0 if lanes_last else -1  # the axis of the state's components

    def halves(y):  # (position, velocity) of a state
        return (y[:3], y[3:]) if lanes_last else (y[..., :3], y[..., 3:])

    def squared_norm(x):  # per lane, of a position or a velocity
        x = x if lanes_last else jnp.moveaxis(x, -1, 0)
        return x[0] * x[0] + x[1] * x[1] + x[2] * x[2]

    def position(y):  # of a state, or of Stormer's pair (r, d)
        return y[0] if isinstance(y, tuple) else halves(y)[0]

    def radius(y):
        return jnp.sqrt(squared_norm(position(y)))

    def all_finite(y):  # per lane
        return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x), axis=split) for x in jax.tree_util.tree_leaves(y)]), 0)

    def lane(mask):  # a per-lane mask broadcast against the state layout
        return mask[None, :] if lanes_last else mask[:, None]

    def phase_weights(slot):  # (2, K): the predictor's and corrector's weights by ring slot, for step i
        return lax.dynamic_index_in_dim(by_phase, slot, 0, keepdims=False)  # where slot = i mod K

    def state(y, history, h, i):
        """Stormer: the state [r, v] at y = (r, r - r(t - h)) after step i, each lane's velocity from the ring
        as it was after the lane's last step; the initial velocity of a lane that never stepped. Lanes still
        flying share one row of weights; a lane that stopped takes its own, computed only when there is one."""
        (r, d), (ring, steps, v0) = y, history
        flying = jnp.tensordot(lax.dynamic_index_in_dim(vel_by_phase, jnp.mod(i, back), 0, keepdims=False), ring,
                               axes=1)

        def with_stopped():
            w = vel[jnp.mod(steps[None, :] - 1 - jnp.arange(back)[:, None], back)]  # (K, N): slot -> weight
            own = jnp.sum(ring * (w[:, None, :] if lanes_last else w[:, :, None]), axis=0)
            return jnp.where(lane(steps == i), flying, own)
        sums = lax.cond(jnp.all((steps == i) | (steps == 0)), lambda: flying, with_stopped)
        return jnp.concatenate([r, jnp.where(lane(steps == 0), v0, d / h + h * sums)], axis=split)

    def step(carry, f, a, h):
        """One step of the whole population, from t = i h; carry = (i, y, status, event_t, history, r2_hit: the
        squared radius below r_min of lanes that hit). The history is a ring (K, ...) that step i writes at
        slot i mod K, so nothing is shifted or copied: f for Adams; for Stormer, a with each lane's count of
        steps (a lane that stops leaves its slots as they were) and the initial velocities."""
        i, y, status, event_t, history, r2_hit = carry
        t = i * h
        slot = jnp.mod(i, back)
        if adams:  # PECE: predict (Bashforth), evaluate, correct (Moulton), evaluate
            sums = jnp.tensordot(phase_weights(slot), history, axes=1)  # both sums in one pass over the ring
            y_new = y + h * (c0 * f(t + h, y + h * sums[0]) + sums[1])
        elif stormer:  # PECE on the second difference of r: predict (Stormer), evaluate, correct (Cowell), evaluate
            (r, d), (ring, steps, v0) = y, history
            sums = jnp.tensordot(phase_weights(slot), ring, axes=1)
            d_new = d + h * h * (c0 * a(t + h, r + (d + h * h * sums[0])) + sums[1])
            y_new = (r + d_new, d_new)
        else:
            y_new = rk8(f, t, y, h)
        # sums of squares, not norms: no square root per lane and step (Stormer's r finite makes d finite)
        r2_new = squared_norm(position(y_new))
        finite = jnp.isfinite(r2_new)
        if not stormer:
            finite &= jnp.isfinite(squared_norm(halves(y_new)[1]))
        active = status == OK
        hit = active & finite & (r2_new < r_min * r_min)
        blown = active & ~finite
        event_t = jnp.where(hit | blown, t, event_t)  # the step's start; `impact_time` adds the fraction
        r2_hit = jnp.where(hit, r2_new, r2_hit)
        status = jnp.where(hit, IMPACT, jnp.where(blown, NON_FINITE, status))
        on = status == OK
        if adams:
            history = lax.dynamic_update_index_in_dim(history, f(t + h, y_new), slot, 0)
        elif stormer:
            kept = lax.dynamic_index_in_dim(ring, slot, 0, keepdims=False)  # a lane that stops keeps its slot
            a_new = jnp.where(lane(on), a(t + h, y_new[0]), kept)
            history = (lax.dynamic_update_index_in_dim(ring, a_new, slot, 0), jnp.where(on, i + 1, steps), v0)
        y = jax.tree_util.tree_map(lambda new, old: jnp.where(lane(on), new, old), y_new, y)
        return i + 1, y, status, event_t, history, r2_hit

    def impact_time(y, status, event_t, r2_hit, h):
        """The event time of lanes that hit while stepping: from the start of their last step (event_t), the
        fraction of it linear in radius between the frozen state above r_min and the state below it."""
        stepped = (status == IMPACT) & (r2_hit >= 0.0)
        r_old, r_new = radius(y), jnp.sqrt(jnp.where(stepped, r2_hit, 1.0))
        frac = jnp.clip((r_old - r_min) / jnp.where(r_old > r_new, r_old - r_new, 1.0), 0.0, 1.0)
        return jnp.where(stepped, event_t + frac * h, event_t)

    def chunk(carry, f, a, h, substeps):
        # `substeps` steps, or fewer once no lane flies on: a part whose lanes have all stopped costs no more.
        # The multistep schemes check in blocks of 16 steps (free); RK8 each step (nested loops halve its speed)
        end = carry[0] + substeps
        flying = lambda c: (c[0] < end) & jnp.any(c[2] == OK)
        if adams or stormer:
            def block(c):
                stop = jnp.minimum(c[0] + 16, end)
                return lax.while_loop(lambda c: c[0] < stop, lambda c: step(c, f, a, h), c)
        else:
            block = lambda c: step(c, f, a, h)
        carry = lax.while_loop(flying, block, carry)
        return carry, (state(carry[1], carry[4], h, carry[0]) if stormer else carry[1])

    def start(y, f, status, h):
        """(history, y, status) for step 0: the back values f(t_0), f(t_-1), ... (Adams) or a(t_0), a(t_-1),
        ... (Stormer, with y = (r, r - r(t_-1))) from RK8 steps backwards; lanes that fail there are
        flagged NON_FINITE."""
        if not (adams or stormer):
            return (), y, status

        def back_step(carry, j):  # each step's f at its end is the next one's first stage
            yb, fb, bad = carry
            yb = rk8(f, -(j - 1) * h, yb, -h, fb)
            fb = f(-j * h, yb)
            return (yb, fb, bad | ~all_finite(yb) | (radius(yb) < r_min)), (fb, halves(yb)[0])

        f0 = f(0.0, y)
        carry, (rest, r_back) = lax.scan(back_step, (y, f0, jnp.zeros_like(status, dtype=bool)), jnp.arange(1, back))
        history = [f0] + list(rest)
        r_back = r_back[0]
        status = jnp.where(carry[2] & (status == OK), NON_FINITE, status)
        # ring order for step i = 0: f(t_-j) in slot -1 - j mod K
        if adams:
            return jnp.stack(history[::-1]), y, status
        (r, v), ring = halves(y), jnp.stack([halves(fj)[1] for fj in history[::-1]])
        return (ring, jnp.zeros_like(status), v), (r, r - r_back), status

    def run(y0, params, h, substeps, model):
        f = fast if lanes_last else (lambda t, y: model.vector_field(t, y, params))
        a = (lambda t, r: jnp.stack(rows(r[0], r[1], r[2]))) if lanes_last else (
            lambda t, r: model.acceleration(t, r, params))  # of the position alone (checked by the caller)
        x0 = y0.T if lanes_last else y0
        status0 = jnp.where(radius(x0) < r_min, IMPACT, OK).astype(jnp.int32)
        history, y, status0 = start(x0, f, status0, h)
        event_t0 = jnp.where(status0 != OK, 0.0, jnp.inf)
        carry0 = (jnp.asarray(0), y, status0, event_t0, history, jnp.full_like(event_t0, -1.0))
        lanes_first = lambda x: x.T if lanes_last else x  # (N, 6)
        if adams or stormer:  # each output written in place into one array of the final layout

            def output(k, c):
                c, states = c
                c, x = chunk(c, f, a, h, substeps)
                return c, lax.dynamic_update_slice_in_dim(states, lanes_first(x)[:, None], k + 1, axis=1)
            states0 = jnp.zeros((y0.shape[0], n_out + 1, 6), y0.dtype).at[:, 0].set(lanes_first(x0))
            (_, y, status, event_t, _, r2_hit), states = lax.fori_loop(0, n_out, output, (carry0, states0))
        else:  # stacked: with that array in its loop, XLA places RK8's stages where they run at half the speed

            def output(c, _):
                c, x = chunk(c, f, a, h, substeps)
                return c, lanes_first(x)
            (_, y, status, event_t, _, r2_hit), ys = lax.scan(output, carry0, None, length=n_out)
            states = jnp.swapaxes(jnp.concatenate([lanes_first(x0)[None], ys], axis=0), 0, 1)  # (N, K, 6)
        event_t = impact_time(y, status, event_t, r2_hit, h)
        return BatchResult(h * substeps * jnp.arange(n_out + 1), states, status, event_t)

    return jax.jit(run, compiler_options=wide_vector_options() if wide else None)
