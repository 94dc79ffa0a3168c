"""`rendezvous(problem, ...)`: evolutionary search, gradient refinement, verification; checkpoints and resume."""
from __future__ import annotations

import json
import sys
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields, replace
from functools import lru_cache, partial
from pathlib import Path
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..compiled import on_threads, pad_lanes, quick_compile_options, stored_program
from ..dynamics.forces import ForceModel
from ..time import DEFAULT_EPOCH
from .de import DEState, de_propose, de_sample, de_select
from .local import GRADIENT_ROWS, MAX_ITERATIONS, SEARCH_ITERATIONS, polish_with_slsqp, without_small_burns
from .perturbed import ephemerides, evaluate_plan_in_model, gradient_model, steps_for_candidates
from .plan import RendezvousResult, cheapest_first, dynamics_name, fly_plan, verify_plan, within_limits
from .problem import RendezvousProblem, evaluate_plan_weights, fitness
from .refine import refine

REFINE_PENALTY_WEIGHT = 100.0  # stiffer than the search's, so that refined plans end inside the limits
MIN_POPULATION = 20
MODEL_LEARNING_RATE = 5e-4  # the perturbed stage starts next to a two-body optimum: smaller Adam steps


@dataclass(frozen=True)
class SearchSettings:
    """The optimiser's settings and their defaults, one home for `rendezvous()`, scenario files and the CLI."""

    population: int = 4096     # candidates per generation
    generations: int = 300     # generations of differential evolution
    seed: int = 0              # random seed
    refine_top: int = 32       # best candidates refined by gradients at the end
    refine_steps: int = 2000   # Adam steps of the final refinement
    memetic_steps: int = 100   # Adam steps on the elite after every chunk
    chunk: int = 20            # generations per compiled call (and per checkpoint)
    model_steps: int = 20      # Adam steps of the stage in the force model
    slsqp_starts: int = 8      # cheapest candidates polished by SLSQP, the limits as constraints
    slsqp_every: int = 3       # chunks between those polishes of the elite during the search (0: at the end only)


SEARCH_DEFAULTS = SearchSettings()


def _population_sharding(devices):
    from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

    mesh = Mesh(np.asarray(devices), ("pop",))
    return NamedSharding(mesh, P("pop")), NamedSharding(mesh, P("pop", None)), NamedSharding(mesh, P())


# settings that shape the search between checkpoints: a resume must use the same ones to continue exactly
_SEARCH_SETTINGS = ("population", "refine_top", "memetic_steps", "chunk", "seed", "slsqp_starts", "slsqp_every")


def _identity(problem: RendezvousProblem, settings: dict) -> dict:
    """What a checkpoint belongs to: the problem's numbers and the search settings (JSON-able)."""
    return dict(chaser_state0=list(problem.chaser_state0), target_state0=list(problem.target_state0),
                impulses=problem.impulses, horizon_s=problem.horizon_s, dv_max_km_s=problem.dv_max_km_s,
                r_min_km=problem.r_min_km, epoch=problem.epoch, central=problem.central.name,
                max_revs=problem.max_revs, penalty_weight=problem.penalty_weight, **settings)


def _save_checkpoint(path: Path, state: DEState, history, evaluations, identity: dict, name: str):
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, population=np.asarray(state.population), fitness=np.asarray(state.fitness),
             key=np.asarray(jax.random.key_data(state.key)), generation=int(state.generation),
             history=np.asarray(history, float).reshape(-1, 3), evaluations=evaluations,
             identity=json.dumps(identity), name=name)
    tmp.replace(path)


def _load_checkpoint(path: Path, identity: dict, name: str):
    try:
        with np.load(path, allow_pickle=False) as d:
            d = {k: d[k] for k in d.files}
        saved = json.loads(str(d["identity"]))
        state = DEState(jnp.asarray(d["population"], jnp.float64), jnp.asarray(d["fitness"], jnp.float64),
                        jax.random.wrap_key_data(jnp.asarray(d["key"])), jnp.asarray(int(d["generation"])))
        history, evaluations, saved_name = [tuple(h) for h in d["history"]], int(d["evaluations"]), str(d["name"])
    except Exception as exc:  # a truncated file, another program's npz, a text file: one clear line
        raise ValueError(f"checkpoint {path} is damaged or not a homa_jax rendezvous checkpoint "
                         f"({type(exc).__name__}); delete it or run without --resume") from None
    differ = [k for k in sorted(set(saved) | set(identity)) if saved.get(k) != identity.get(k)]
    if differ:
        shown = "; ".join(f"{k} {saved.get(k)!r} there, {identity.get(k)!r} here" for k in differ[:4])
        raise ValueError(f"checkpoint {path} belongs to another run (scenario {saved_name!r}; this one is {name!r}): "
                         f"{shown}. Resume with the same scenario and settings, or start afresh without --resume")
    return state, history, evaluations


class _SearchPrograms(NamedTuple):
    """What `_compiled` builds for a run (see there)."""

    init: Callable
    advance: Callable
    memetic: Callable
    polish_elite: Callable
    polish_on_one_device: Callable
    slsqp_polish: Callable
    shard: Callable
    elite: Callable
    values_and_gradients: Callable


@lru_cache(maxsize=8)
def _compiled(problem, population, refine_top, devices, memetic_steps) -> _SearchPrograms:
    """The jitted pieces of a run, built once per (problem, sizes, devices): later runs in the same
    process (a resume, a benchmark's second run, tests) reuse their compiled programs. Two programs hold
    the problem: the fitness of half the population (the first population and every generation) and the
    refinement of half the elite (`refine_top` candidates refined by gradients, then their plans; without
    steps, also the values and gradients that SLSQP asks for); the rest is bookkeeping. On one device
    both are kept on disk beside the XLA cache (`stored_program`)."""
    devices = list(devices)
    lo, hi = (jnp.asarray(b) for b in problem.bounds())
    def fit_refine(xi, weights):
        """weights . (stiffer fitness, its total delta-v, final burns, radius violation): what is differentiated
        (the fitness alone for Adam, one quantity a lane for SLSQP); the plan on the search's own scale."""
        stiff, plan = evaluate_plan_weights(problem, xi, (REFINE_PENALTY_WEIGHT, problem.penalty_weight))
        values = jnp.stack([stiff.fitness, stiff.total_dv, stiff.dv_norm[-2], stiff.dv_norm[-1],
                            stiff.radius_violation / 1000.0])
        return weights @ values, (plan, values)

    def polish_program(x, steps, weights):
        """Refined candidates, their plans (fitness on the search's own, softer penalty scale), and the
        values of `local.GRADIENT_ROWS` and the weighted gradient at each."""
        xr, _, (plans, values), gradient = refine(fit_refine, x, lo, hi, steps, has_aux=True, lane_args=(weights,))
        return xr, plans, values, gradient

    sh_vec, sh_mat, sh_rep = _population_sharding(devices)
    sh_state = DEState(sh_mat, sh_vec, sh_rep, sh_rep)
    # XLA runs a CPU program on one core: the population (on one device) and the elite go in halves
    # side by side, the elite so on any number of devices, so that results agree on 1 or N of them
    halves_of = lambda n: 2 if n % 2 == 0 else 1
    pop_parts, elite_parts = halves_of(population), halves_of(refine_top)
    part = refine_top // elite_parts
    fitness_only = jnp.zeros((part, len(GRADIENT_ROWS))).at[:, 0].set(1.0)
    if len(devices) == 1:  # the two programs that hold the problem, kept on disk with the XLA cache
        key, spec = repr(replace(problem, name="")), partial(jax.ShapeDtypeStruct, dtype=jnp.float64)
        # the refinement first: its compilation is the longer, and the search needs it only after a chunk
        polish_part = stored_program(polish_program, "polish", key, spec((part, len(lo))),
                                     jax.ShapeDtypeStruct((), jnp.int64), spec((part, len(GRADIENT_ROWS))),
                                     compiler_options=quick_compile_options())
        fitness_part = stored_program(partial(fitness, problem), "fitness", key,
                                      spec((population // pop_parts, len(lo))))

        def population_fitness(pop):
            # joined on the host and placed as the population's fitness: a jitted join would compile
            # behind the large programs, and a fitness placed otherwise compiles the DE steps twice
            parts = on_threads(lambda p: np.asarray(fitness_part(p)), jnp.split(pop, pop_parts))
            return jax.device_put(np.concatenate(parts), sh_vec)
    else:
        population_fitness = jax.jit(partial(fitness, problem), in_shardings=sh_mat, out_shardings=sh_vec)
        polish_part = jax.jit(polish_program, compiler_options=quick_compile_options())
    join = jax.jit(lambda parts: jax.tree_util.tree_map(lambda *a: jnp.concatenate(a), *parts))
    sample = jax.jit(lambda key: de_sample(key, lo, hi, population), out_shardings=(sh_mat, sh_rep))
    propose = jax.jit(lambda state: de_propose(state, lo, hi), out_shardings=(sh_mat, sh_rep))
    select = jax.jit(de_select, out_shardings=sh_state)

    def init(key):
        pop, key = sample(key)
        return DEState(pop, population_fitness(pop), key, jax.device_put(jnp.asarray(0), sh_rep))

    def advance(state, n):
        # one generation per call of the same three programs: dispatched without waiting, so that the
        # chunk costs no more than one program would, and the fitness compiles once whatever n is
        for _ in range(n):
            trial, key = propose(state)
            state = select(state, trial, population_fitness(trial), key)
        return state

    def polish_on_one_device(x, steps):
        # the elite is small: refining it on the first device alone runs the same compiled program
        # whatever the number of devices, so that results agree to the last bit on 1 or N devices
        steps = jnp.asarray(steps, jnp.int64)
        parts = on_threads(lambda xp: jax.block_until_ready(polish_part(xp, steps, fitness_only)[:2]),
                           jnp.split(jax.device_put(x, devices[0]), elite_parts))
        xr, plans = join(parts)
        return jax.device_put(xr, sh_rep), jax.device_put(plans, sh_rep)

    no_steps = jnp.asarray(0, jnp.int64)

    def values_and_gradients(xs):
        """`local.GRADIENT_ROWS` at candidates xs (K, D), and the gradients of rows 1-4 (K, 4, D), from the
        refinement program without steps: its lanes hold copies of the candidates, each asked for one
        gradient (lane 4k + j: candidate k, row j + 1), as few calls as its lanes allow."""
        xs = np.asarray(xs)
        pairs = [(k, row) for k in range(len(xs)) for row in range(1, 5)]
        values, gradients = np.empty((len(xs), len(GRADIENT_ROWS))), np.empty((len(xs), 4, xs.shape[1]))
        for first in range(0, len(pairs), part):
            k, row = np.asarray(pairs[first : first + part]).T
            weights = np.zeros((part, len(GRADIENT_ROWS)))
            weights[np.arange(len(k)), row] = 1.0
            lanes = jax.device_put(pad_lanes(xs[k], part), devices[0])  # as the elite's: the same program
            _, _, v, g = polish_part(lanes, no_steps, jnp.asarray(weights))
            values[k], gradients[k, row - 1] = np.asarray(v)[: len(k)], np.asarray(g)[: len(k)]
        return values, gradients

    @jax.jit
    def insert(state, elite, x, f):
        better = f < state.fitness[elite]
        pop = state.population.at[elite].set(jnp.where(better[:, None], x, state.population[elite]))
        fit = state.fitness.at[elite].set(jnp.where(better, f, state.fitness[elite]))
        return DEState(pop, fit, state.key, state.generation)

    def elite(state):
        return jax.device_put(jnp.argsort(state.fitness)[:refine_top], sh_rep)

    def memetic(state):
        best = elite(state)
        x, plans = polish_on_one_device(state.population[best], memetic_steps)
        return insert(state, best, x, plans.fitness)

    def slsqp_polish(x, plans, starts, max_iterations):
        """Candidates x (K, D), whose plans are given, after `local.polish_with_slsqp`, with their plans
        evaluated again; returns (x, plans, evaluations)."""
        xs, n = polish_with_slsqp(problem, values_and_gradients, np.asarray(x), plans, starts, max_iterations)
        x, plans = polish_on_one_device(jnp.asarray(xs), 0)
        return x, plans, n + len(xs)

    def polish_elite(state, starts):
        """The cheapest `starts` of the elite polished by SLSQP and put back where better; returns (state,
        evaluations)."""
        best = elite(state)
        x, plans = polish_on_one_device(state.population[best], 0)
        x, plans, n = slsqp_polish(x, plans, starts, SEARCH_ITERATIONS)
        return insert(state, best, x, plans.fitness), n + refine_top

    def shard(state):
        return jax.device_put(state, sh_state)

    return _SearchPrograms(init, advance, memetic, polish_elite, polish_on_one_device, slsqp_polish, shard, elite,
                           values_and_gradients)


def rendezvous(problem: RendezvousProblem, *, population: int = SEARCH_DEFAULTS.population,
               generations: int = SEARCH_DEFAULTS.generations, seed: int = SEARCH_DEFAULTS.seed,
               refine_top: int = SEARCH_DEFAULTS.refine_top, refine_steps: int = SEARCH_DEFAULTS.refine_steps,
               memetic_steps: int = SEARCH_DEFAULTS.memetic_steps, chunk: int = SEARCH_DEFAULTS.chunk,
               model_steps: int = SEARCH_DEFAULTS.model_steps, slsqp_starts: int = SEARCH_DEFAULTS.slsqp_starts,
               slsqp_every: int = SEARCH_DEFAULTS.slsqp_every,
               checkpoint: str | Path | None = None, resume: bool = False, progress: bool = True,
               devices=None) -> RendezvousResult:
    """Optimise an N-impulse rendezvous.

    Differential evolution over the whole population (vmapped, jitted, `chunk` generations per call,
    sharded over `devices` along the population axis; on one device its halves run side by side on two
    threads, as do the elite's refinements, since XLA runs a CPU program on one core). After every chunk
    the `refine_top` best candidates take `memetic_steps` Adam steps on the penalised total delta-v
    through the implicit Lambert gradients and go back into the population when better (a memetic search:
    gradients sharpen the elite, evolution keeps exploring). Every `slsqp_every` chunks the `slsqp_starts`
    cheapest of the elite are polished by SLSQP with the impulse and radius limits as constraints
    (`local.slsqp`: the penalty's kinks stop Adam short of the constrained optimum) and go back too, so
    that evolution works from local optima. At the end the `refine_top` best distinct candidates are
    refined for `refine_steps`, the `slsqp_starts` cheapest of them are polished by SLSQP, and the cheapest
    plan that passes independent verification is returned, without its free burns below 1 m/s where the
    plan costs no more without them (`local.without_small_burns`; `result.flown` says which burns remain).
    For a problem whose dynamics is a `ForceModel`, these two-body plans start the perturbed stage:
    `model_steps` Adam steps on the same decision vector with every arc flown in the model and the final
    arc shot to the target there (`perturbed.evaluate_plan_in_model`); for a model with tabulated terms
    (a full field, Sun, Moon, drag, SRP) the steps fly its zonal part (`perturbed.gradient_model`) and
    the refined plans are shot again in the model itself. Then verification in the model.
    A result that is not feasible comes with a RuntimeWarning.

    Deterministic from `seed` (also across 1 or several devices). A checkpoint (npz) is written every
    `chunk` generations and on Ctrl-C; `resume=True` continues from it. With JAX's persistent compilation
    cache on (the CLI turns it on), the traced programs are kept there too, so a later process with the same
    problem and sizes neither traces nor compiles them."""
    if population < MIN_POPULATION:
        raise ValueError(f"population must be at least {MIN_POPULATION} (each mutation draws from the best 10 %, "
                         f"at least two candidates), got {population}; the Table 1 default is 4096")
    if min(generations, refine_steps, memetic_steps, model_steps, slsqp_starts, slsqp_every) < 0:
        raise ValueError("generations, refine_steps, memetic_steps, model_steps, slsqp_starts and slsqp_every must be "
                         "non-negative")
    if chunk < 1:
        raise ValueError(f"chunk (generations per compiled call) must be at least 1, got {chunk}")
    devices = list(devices) if devices is not None else jax.devices()
    if population % len(devices):
        raise ValueError(f"population {population} must be a multiple of the {len(devices)} devices it is sharded on")
    refine_top = max(1, min(refine_top, population))
    search = replace(problem, dynamics="two-body", epoch=DEFAULT_EPOCH)  # one compiled search for any model and epoch
    if progress and not resume:
        print("compiling the search (about 20 s the first time; compiled programs are cached for later "
              "runs)...", file=sys.stderr, flush=True)
    t_start = time.perf_counter()  # tracing and compilation count in the run's times
    programs = _compiled(search, population, refine_top, tuple(devices), memetic_steps)

    ckpt = Path(checkpoint) if checkpoint is not None else None
    settings = dict(population=population, generations=generations, seed=seed, refine_top=refine_top,
                    refine_steps=refine_steps, memetic_steps=memetic_steps, chunk=chunk, model_steps=model_steps,
                    slsqp_starts=slsqp_starts, slsqp_every=slsqp_every)
    identity = _identity(problem, {k: settings[k] for k in _SEARCH_SETTINGS})
    history, evaluations = [], 0
    if resume:
        if ckpt is None or not ckpt.exists():
            raise FileNotFoundError(f"--resume: no checkpoint at {ckpt}")
        state, history, evaluations = _load_checkpoint(ckpt, identity, problem.name)
        state = programs.shard(state)
    else:
        state = programs.init(jax.random.key(seed))
        evaluations = population
    pace_from, reported = None, -1  # (generation, seconds) of the first report; the last tenth printed
    try:
        while int(state.generation) < generations:
            n = min(chunk, generations - int(state.generation))
            # the state is replaced only once a whole chunk (generations, memetic step, SLSQP) is done, so that
            # an interrupt anywhere saves a chunk boundary, from which a resume continues exactly
            nxt = programs.advance(state, n)
            spent = n * population
            if memetic_steps > 0:
                nxt = programs.memetic(nxt)
                spent += (memetic_steps + 2) * refine_top
            if slsqp_every > 0 and slsqp_starts > 0 and (int(nxt.generation) // chunk) % slsqp_every == 0:
                nxt, n_evaluations = programs.polish_elite(nxt, slsqp_starts)
                spent += n_evaluations
            state, evaluations = nxt, evaluations + spent
            best = float(jnp.min(state.fitness))
            history.append((int(state.generation), best, time.perf_counter() - t_start))
            if progress:
                elapsed = time.perf_counter() - t_start
                pace_from = pace_from or (int(state.generation), elapsed)
                # the elite's plans from the refinement's program, evaluated without steps: no program of its own
                elite_plans = programs.polish_on_one_device(state.population[programs.elite(state)], 0)[1]
                plan = jax.tree_util.tree_map(lambda a: np.asarray(a)[0], elite_plans)
                reported = _progress(int(state.generation), generations, search, plan, elapsed, pace_from, reported)
            if ckpt is not None:
                _save_checkpoint(ckpt, state, history, evaluations, identity, problem.name)
    except KeyboardInterrupt:
        if ckpt is not None:
            _save_checkpoint(ckpt, state, history, evaluations, identity, problem.name)
            print(f"\ninterrupted: checkpoint saved to {ckpt} at generation {int(state.generation)}; "
                  "continue with --resume", file=sys.stderr)
        raise
    if progress and sys.stderr.isatty():
        print(file=sys.stderr)

    # final refinement of the best distinct candidates, padded with the next best to refine_top rows so
    # that it reuses the compiled `polish` of the memetic steps
    fit = np.asarray(state.fitness)
    order = np.argsort(fit, kind="stable")
    _, first = np.unique(np.round(fit[order], 9), return_index=True)
    distinct = order[np.sort(first)]
    picks = np.concatenate([distinct, np.setdiff1d(order, distinct, assume_unique=True)])[:refine_top]
    xr, plans = programs.polish_on_one_device(state.population[jnp.asarray(picks)], refine_steps)
    evaluations += (refine_steps + 2) * len(picks)
    if slsqp_starts > 0:
        xr, plans, n_polish = programs.slsqp_polish(xr, plans, slsqp_starts, MAX_ITERATIONS)
        xr, plans, n_removal = _remove_small_burns(search, programs, np.asarray(xr), plans)
        evaluations += n_polish + n_removal
    best = _pick(problem, np.asarray(xr), plans)
    if isinstance(problem.dynamics, ForceModel):
        two_body = best
        xr, model_plans, compile_s, run_s, builds_s, steps = _model_stage(problem, xr, plans, model_steps)
        evaluations += (model_steps + 2) * len(picks)
        best = _pick(problem, np.asarray(xr), model_plans)
        best.stage = {"two_body_total_dv_km_s": two_body.total_dv,
                      "two_body_miss_in_model_km": two_body.verification["position_error_km"],
                      "gradient_dynamics": dynamics_name(gradient_model(problem.dynamics)),
                      "compile_s": compile_s, "compile_builds_s": builds_s, "seconds": run_s,
                      "rk8_steps_per_plan": sum(steps.arcs) + steps.final}
    best.history, best.evaluations, best.seconds = history, evaluations, time.perf_counter() - t_start
    best.settings = settings
    if not best.feasible:
        warnings.warn(f"no feasible plan found: the best one misses the target by "
                      f"{best.verification['position_error_km']:.3g} km in {best.verification['dynamics']} "
                      "dynamics or breaks a limit (see result.verification)", RuntimeWarning, stacklevel=2)
    return best


_STAGE_ARGUMENTS = ("chaser_state0", "target_state0", "epoch", "dynamics", "name")


class _Stage:
    """A problem as the perturbed stage's programs see it: the states (through the ephemerides), the epoch
    and the model's tables are their arguments, so that problems differing only there share them."""

    def __init__(self, problem):
        leaves, tree = jax.tree_util.tree_flatten(problem.dynamics)
        self.problem = problem
        self.key = (tuple(getattr(problem, f.name) for f in fields(problem) if f.name not in _STAGE_ARGUMENTS), tree,
                    tuple(jax.ShapeDtypeStruct(np.shape(a), np.result_type(a)) for a in leaves))

    def __hash__(self):
        return hash(self.key)

    def __eq__(self, other):
        return self.key == other.key


@lru_cache(maxsize=8)
def _model_evaluator(stage: _Stage, steps, shape):
    """The candidates' plans in the force model, compiled for candidates of `shape`."""
    problem = stage.problem
    run = lambda x, eph, model: jax.vmap(lambda xi: evaluate_plan_in_model(problem, xi, steps, eph, model=model))(x)
    x = jax.ShapeDtypeStruct(shape, jnp.float64)
    return jax.jit(run).lower(x, ephemerides(problem), problem.dynamics).compile()


@lru_cache(maxsize=8)
def _model_refiner(stage: _Stage, steps, shape):
    """The perturbed stage's refinement compiled for candidates of `shape`."""
    problem = stage.problem

    def run(x, lo, hi, eph, model, n):  # bounds by candidate: removed burns stay removed
        one = lambda xi: evaluate_plan_in_model(problem, xi, steps, eph, REFINE_PENALTY_WEIGHT, model).fitness
        return refine(one, x, lo, hi, n, learning_rate=MODEL_LEARNING_RATE)

    x = jax.ShapeDtypeStruct(shape, jnp.float64)
    return jax.jit(run).lower(x, x, x, ephemerides(problem), problem.dynamics, 0).compile()


def _timed(build, *args):
    """build(*args) and the seconds it took: its compilation, or nothing where its cache held the program."""
    t0 = time.perf_counter()
    return build(*args), time.perf_counter() - t0


def _model_stage(problem, x, two_body_plans, n_steps):
    """The perturbed stage: the candidates x (K, D), whose two-body plans are given, refined by gradients
    through `gradient_model(problem.dynamics)`, then evaluated in problem.dynamics. Returns (refined x,
    their plans in the model, seconds spent waiting for compilation, seconds of refinement and evaluation,
    the two programs' compile times summed (they overlap), steps)."""
    steps = steps_for_candidates(problem, two_body_plans)
    gradient_problem = replace(problem, dynamics=gradient_model(problem.dynamics))
    shape = tuple(np.shape(x))
    with ThreadPoolExecutor(1) as pool:  # XLA runs the refinement on one core: the evaluator compiles beside it
        evaluating = pool.submit(_timed, _model_evaluator, _Stage(problem), steps, shape)
        refiner, refine_s = _timed(_model_refiner, _Stage(gradient_problem), steps, shape)
        t0 = time.perf_counter()
        lo, hi = problem.bounds_keeping_removed(x)
        xr, _ = refiner(jnp.asarray(x), lo, hi, ephemerides(gradient_problem), gradient_problem.dynamics, n_steps)
        xr = jax.block_until_ready(xr)
        t_refined = time.perf_counter()
        evaluator, evaluate_s = evaluating.result()
        wait_s = time.perf_counter() - t_refined  # what is left of the evaluator's compilation
        plans = jax.tree_util.tree_map(np.asarray, evaluator(xr, ephemerides(problem), problem.dynamics))
    return (np.asarray(xr), plans, refine_s + wait_s, time.perf_counter() - t0 - wait_s, refine_s + evaluate_s,
            steps)


def _remove_small_burns(problem, programs, xs, plans):
    """xs (K, D) and their plans with the cheapest (`cheapest_first`) replaced by itself without its free burns
    below `local.SMALL_BURN_KM_S` (`without_small_burns`), where that plan is within every limit and costs no
    more delta-v; returns (xs, plans, evaluations)."""
    host = jax.tree_util.tree_map(np.asarray, plans)
    row = cheapest_first(problem, host)[0]
    found = without_small_burns(problem, programs.values_and_gradients, xs[row], host.dv_norm[row])
    if found is None:
        return xs, plans, 0
    tried = xs.copy()
    tried[row] = found[0]
    _, tried_plans = programs.polish_on_one_device(jnp.asarray(tried), 0)
    new = jax.tree_util.tree_map(lambda a: np.asarray(a)[row], tried_plans)
    keep = within_limits(problem, new.limit_violation, new.radius_violation) and new.total_dv <= host.total_dv[row]
    evaluations = found[2] + len(xs)
    return (tried, tried_plans, evaluations) if keep else (xs, plans, evaluations)


def _pick(problem, xs, plans, verify_at_most: int = 4) -> RendezvousResult:
    """The cheapest of the candidates xs (K, D), whose plans are given, that passes verification, trying
    them by evaluated cost (those within every limit first); if none of the first few passes, the
    cheapest, marked infeasible."""
    plans = jax.tree_util.tree_map(np.asarray, plans)
    tried = []
    for i in cheapest_first(problem, plans)[:verify_at_most]:
        times, dv = plans.times[i], plans.dv[i]
        flight = fly_plan(problem, times, dv)
        check = verify_plan(problem, times, dv, flight)
        tried.append(RendezvousResult(problem, xs[i], times, dv, float(plans.total_dv[i]), bool(check["ok"]),
                                      check, flight=flight))
        if check["ok"]:
            return tried[-1]
    return tried[0]


def _progress(gen, total, problem, plan, elapsed_s, pace_from, last_line):
    """One progress report: the best candidate's total delta-v and whether it is within every limit (its
    penalised fitness is not a delta-v), elapsed time and, from the pace since the first report (which
    includes compilation), an estimate of the rest. On a terminal one line redrawn in place; otherwise
    (a log) a plain line at each tenth of the run. Returns the tenth reported."""
    over, below = float(plan.limit_violation), float(plan.radius_violation)
    status = "feasible" if within_limits(problem, over, below) else \
        f"infeasible ({over:.3g} km/s over a limit, {below:.3g} km below r_min)"
    gen0, t0 = pace_from
    eta = f", about {(elapsed_s - t0) / (gen - gen0) * (total - gen):.0f} s left" if gen > gen0 else ""
    text = f"generation {gen}/{total}  best {float(plan.total_dv):.4f} km/s {status}  {elapsed_s:.0f} s{eta}"
    if sys.stderr.isatty():
        width = 30
        bar = int(width * gen / max(total, 1))
        print(f"\r[{'#' * bar}{'.' * (width - bar)}] {text}   ", end="", file=sys.stderr, flush=True)
        return last_line
    tenth = int(10 * gen / max(total, 1))
    if tenth > last_line or gen == total:
        print(text, file=sys.stderr, flush=True)
    return tenth
