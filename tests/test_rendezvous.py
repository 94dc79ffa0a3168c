import dataclasses
import json
import logging
import os
import signal
import subprocess
import sys
import textwrap
import threading
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import homa_jax as hj
from homa_jax import cli
from homa_jax.cases import get_case
from homa_jax.optimize import RendezvousProblem, rendezvous, verify_plan
from homa_jax.optimize import evaluate_plan, grad_total_dv_wrt_times, total_dv_of_times
from homa_jax.optimize.problem import evaluate_plan_weights
from homa_jax.optimize.scenario import TABLE1, load_scenario, scenario_from_dict

MU = hj.EARTH.mu
ROOT = Path(__file__).resolve().parents[1]
evaluate = jax.jit(evaluate_plan, static_argnums=0)


def small_problem():
    # coplanar-ish LEO to a slightly higher, slightly inclined orbit: easy, so that small budgets solve it;
    # zero-revolution final arcs keep its compilation short (Table 1's test covers multi-revolution arcs)
    chaser = get_case("iss").state()
    target = hj.coe_to_rv(np.array([7400.0, 0.01, np.radians(52.0), np.radians(2.0), 0.0, np.radians(40.0)]), MU)
    return RendezvousProblem(chaser, target, impulses=3, horizon_s=30000.0, dv_max_km_s=1.0, max_revs=0)


# the small problem's runs share one set of compiled programs (same population, elite and memetic steps)
SMALL_RUN = dict(population=64, refine_top=4, memetic_steps=20, chunk=5, slsqp_every=2, progress=False)


def small_run_values_and_gradients(problem):
    """The values and gradients SLSQP asks for (`local.GRADIENT_ROWS`), from SMALL_RUN's compiled programs."""
    from homa_jax.optimize.run import _compiled

    return _compiled(problem, SMALL_RUN["population"], SMALL_RUN["refine_top"], tuple(jax.devices()),
                     SMALL_RUN["memetic_steps"]).values_and_gradients


def test_small_problem_is_solved_and_verified():
    problem = small_problem()
    result = rendezvous(problem, generations=40, seed=1, refine_steps=300, **SMALL_RUN)
    assert result.feasible, result.verification
    assert result.verification["position_error_km"] < 1e-3


def test_slsqp_takes_the_refined_plan_to_a_stationary_point_of_the_total_dv():
    # Adam on the penalised delta-v stops short of the optimum; SLSQP on the delta-v itself (no limit binds in
    # this easy problem) ends where its gradient, by central differences of the evaluated plan, vanishes
    problem = small_problem()

    def gradient_norm(x, h=1e-7):
        steps = h * np.eye(len(x))
        return np.linalg.norm([(float(evaluate(problem, x + e).total_dv) - float(evaluate(problem, x - e).total_dv))
                               / (2 * h) for e in steps])

    kw = dict(generations=40, seed=1, refine_steps=300, **SMALL_RUN)
    adam = rendezvous(problem, slsqp_starts=0, **kw)
    polished = rendezvous(problem, **kw)
    assert polished.feasible and polished.total_dv < adam.total_dv - 1e-4
    assert gradient_norm(np.asarray(adam.x)) > 1e-3
    assert gradient_norm(np.asarray(polished.x)) < 1e-4


def test_slsqp_starts_in_lock_step_end_where_each_alone_does():
    # one batched evaluation serves every start still going; a run's results must not depend on the others
    from homa_jax.optimize.local import slsqp, slsqp_lockstep

    problem = small_problem()
    values_and_gradients = small_run_values_and_gradients(problem)
    lo, hi = problem.bounds()
    x0s = np.random.default_rng(3).uniform(lo, hi, (3, problem.dimension))
    together = slsqp_lockstep(values_and_gradients, x0s, lo, hi, problem.dv_max_km_s, max_iterations=30)
    one = lambda x: tuple(a[0] for a in values_and_gradients(x[None]))
    alone = [slsqp(one, x0, lo, hi, problem.dv_max_km_s, max_iterations=30) for x0 in x0s]
    assert len({n for *_, n in together}) > 1  # the runs took different numbers of steps
    for (x, values, n), (x_alone, values_alone, n_alone) in zip(together, alone):
        np.testing.assert_array_equal(x, x_alone)
        np.testing.assert_array_equal(values, values_alone)
        assert n == n_alone


def test_a_small_free_burn_is_removed_and_what_is_left_is_a_stationary_plan_of_one_burn_fewer():
    # the small problem's only free burn cut to 0.5 m/s, then removed: the burns left must make the optimum
    # (a stationary point: no limit binds) of the same transfer posed with two impulses
    from homa_jax.optimize.local import without_small_burns

    problem = small_problem()
    values_and_gradients = small_run_values_and_gradients(problem)
    x = np.array(rendezvous(problem, generations=40, seed=1, refine_steps=300, **SMALL_RUN).x)
    burn = problem.free_burn_columns(0)
    x[burn] *= 5e-4 / np.linalg.norm(x[burn])
    dv_norm = np.asarray(evaluate(problem, x).dv_norm)
    assert without_small_burns(problem, values_and_gradients, x, dv_norm * 1e3) is None  # none small: nothing done
    x_removed, values, _ = without_small_burns(problem, values_and_gradients, x, dv_norm)
    assert np.all(x_removed[burn] == 0.0)
    plan = jax.tree_util.tree_map(np.asarray, evaluate(problem, x_removed))
    assert plan.dv_norm[0] == 0.0 and plan.total_dv < dv_norm.sum()
    np.testing.assert_allclose(plan.total_dv, values[1], rtol=1e-12)  # SLSQP's, from the refinement's program
    two = dataclasses.replace(problem, impulses=2)
    x2 = np.asarray(two.encode(plan.times[1:], np.zeros((0, 3))))
    np.testing.assert_allclose(float(evaluate(two, x2).total_dv), plan.total_dv, rtol=1e-12)
    h = 1e-7
    gradient = [(float(evaluate(two, x2 + e).total_dv) - float(evaluate(two, x2 - e).total_dv)) / (2 * h)
                for e in h * np.eye(len(x2))]
    assert np.linalg.norm(gradient) < 1e-4, gradient


def test_removed_burns_stay_removed_in_later_refinements():
    from homa_jax.optimize.refine import refine

    problem = small_problem()
    lo, hi = problem.bounds()
    x = np.tile(lo + 0.75 * (hi - lo), (2, 1))
    x[0, problem.free_burn_columns(0)] = 0.0  # row 0 has its burn removed, row 1 a burn of zero along one axis only
    x[1, problem.free_burn_columns(0).start] = 0.0
    lo, hi = problem.bounds_keeping_removed(x)
    plain_lo, plain_hi = problem.bounds()
    assert np.all(lo[0, problem.free_burn_columns(0)] == 0.0) and np.all(hi[0, problem.free_burn_columns(0)] == 0.0)
    np.testing.assert_array_equal(lo[1], plain_lo)
    np.testing.assert_array_equal(hi[1], plain_hi)
    # Adam pulls every coordinate towards 0.3; the removed burn's must stay exactly at zero
    xr, _ = jax.jit(refine, static_argnums=0)(lambda xi: jnp.sum((xi - 0.3) ** 2), jnp.asarray(x), lo, hi, 200)
    xr = np.asarray(xr)
    assert np.all(xr[0, problem.free_burn_columns(0)] == 0.0) and np.all(xr[1, problem.free_burn_columns(0)] > 0.1)


def test_a_stored_program_is_traced_once_and_a_damaged_one_again(tmp_path):
    # the optimiser's two programs live on disk beside the XLA cache, so that a later run does not trace them
    from homa_jax.compiled import stored_program

    traced = []

    def program():  # a new function object each time, as in a new process (JAX caches traces per function)
        def f(x, k):
            traced.append(k)
            return jnp.sin(x) * k
        return f

    specs = (jax.ShapeDtypeStruct((3,), jnp.float64), jax.ShapeDtypeStruct((), jnp.int64))
    x, k = jnp.array([0.1, 0.2, 0.3]), jnp.asarray(2, jnp.int64)
    first = stored_program(program(), "sine", "key one", *specs, folder=tmp_path)(x, k)
    again = stored_program(program(), "sine", "key one", *specs, folder=tmp_path)(x, k)
    assert len(traced) == 1 and np.array_equal(first, again)
    np.testing.assert_allclose(first, 2 * np.sin([0.1, 0.2, 0.3]), rtol=1e-15)
    (stored,) = (tmp_path / "homa_jax_programs").iterdir()
    stored.write_bytes(stored.read_bytes()[:100])
    assert np.array_equal(stored_program(program(), "sine", "key one", *specs, folder=tmp_path)(x, k), first)
    stored_program(program(), "sine", "key two", *specs, folder=tmp_path)
    assert len(traced) == 3 and len(list((tmp_path / "homa_jax_programs").iterdir())) == 2


def test_a_stored_program_compiles_with_the_options_it_is_given(tmp_path):
    # the refinement compiles with quick_compile_options(): they must reach XLA (which refuses an unknown one)
    from homa_jax.compiled import quick_compile_options, stored_program

    spec = jax.ShapeDtypeStruct((3,), jnp.float64)
    x = jnp.array([0.1, 0.2, 0.3])
    with pytest.raises(Exception, match="xla_no_such_option"):
        stored_program(jnp.sin, "sine", "key", spec, folder=tmp_path, compiler_options={"xla_no_such_option": 1})(x)
    quick = stored_program(jnp.sin, "sine", "key", spec, folder=tmp_path, compiler_options=quick_compile_options())
    np.testing.assert_allclose(quick(x), np.sin([0.1, 0.2, 0.3]), rtol=1e-15)


def test_verify_plan_rejects_a_wrong_plan():
    problem = small_problem()
    lo, hi = problem.bounds()
    x = 0.5 * (lo + hi)
    plan = jax.tree_util.tree_map(np.asarray, evaluate(problem, x))
    assert verify_plan(problem, plan.times, plan.dv)["position_error_km"] < 1e-3
    bad = plan.dv.copy()
    bad[1, 0] += 1e-3  # 1 m/s off on the middle burn
    v = verify_plan(problem, plan.times, bad)
    assert not v["ok"] and v["position_error_km"] > 1.0
    # the refinement's evaluation at two weights at once: the search's plan is evaluate_plan's, the stiff
    # one weighs its penalties by 100 (the broken 1 m/s plan's candidate, and the middle of the bounds)
    both = jax.jit(lambda x_: evaluate_plan_weights(problem, x_, (100.0, problem.penalty_weight)))
    for xi in (x, lo + 0.9 * (hi - lo)):
        stiff, soft = both(xi)
        for a, b in zip(soft, evaluate(problem, xi)):
            if a is not None:
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        penalised = stiff.total_dv + 100.0 * (stiff.limit_violation + stiff.radius_violation / 1000.0)
        assert stiff.fitness == pytest.approx(min(penalised, 1e3), rel=1e-14)  # capped as a missing solution


def test_gradient_of_total_dv_wrt_times_matches_central_differences():
    problem = small_problem()
    lo, hi = problem.bounds()
    x = lo + 0.37 * (hi - lo)
    plan = evaluate(problem, x)
    times = np.asarray(plan.times)
    free = np.asarray(problem.free_impulses_rtn(jnp.asarray(x)))
    x_again = problem.encode(times, free)  # decodes to the same plan (the interval weights come back normalised)
    np.testing.assert_allclose(problem.decode_times(x_again), times, rtol=1e-13)
    np.testing.assert_allclose(problem.free_impulses_rtn(x_again), free, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(total_dv_of_times(problem, times, free), plan.total_dv, rtol=1e-12)
    g = np.asarray(grad_total_dv_wrt_times(problem, times, free))
    f = lambda t: total_dv_of_times(problem, t, free)  # the program compiled above
    h = 1e-2  # s
    fd = np.array([(f(times + h * e) - f(times - h * e)) / (2 * h) for e in np.eye(len(times))])
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-6 * np.abs(g).max())


def test_same_seed_same_result_and_resume_continues_exactly(tmp_path, capsys):
    problem = small_problem()
    kw = dict(seed=5, refine_steps=0, **SMALL_RUN)
    full = rendezvous(problem, generations=20, **{**kw, "progress": True})
    log = capsys.readouterr().err.splitlines()  # not a terminal: plain lines, the last at the end
    assert log[-1].startswith("generation 20/20  best ") and " km/s " in log[-1] and "\r" not in "".join(log)
    again = rendezvous(problem, generations=20, **kw)
    np.testing.assert_array_equal(full.x, again.x)
    ckpt = tmp_path / "ckpt.npz"
    rendezvous(problem, generations=10, checkpoint=ckpt, **kw)
    resumed = rendezvous(problem, generations=20, checkpoint=ckpt, resume=True, **kw)
    np.testing.assert_array_equal(resumed.x, full.x)
    # another problem, other settings, a damaged file, a foreign file: each refused in one line that says why
    with pytest.raises(ValueError, match="population 64 there, 128 here"):
        rendezvous(problem, generations=20, checkpoint=ckpt, resume=True, **{**kw, "population": 128})
    with pytest.raises(ValueError, match="belongs to another run .* horizon_s 30000.0 there, 29000.0 here"):
        rendezvous(dataclasses.replace(problem, horizon_s=29000.0), generations=20, checkpoint=ckpt, resume=True, **kw)
    damaged = tmp_path / "damaged.npz"
    damaged.write_bytes(ckpt.read_bytes()[:500])
    (tmp_path / "text.npz").write_text("population = 64\n")
    np.savez(tmp_path / "foreign.npz", population=np.zeros((64, problem.dimension)))
    for name in ("damaged.npz", "text.npz", "foreign.npz"):
        with pytest.raises(ValueError, match="is damaged or not a homa_jax rendezvous checkpoint"):
            rendezvous(problem, generations=20, checkpoint=tmp_path / name, resume=True, **kw)
    with pytest.raises(ValueError, match="population must be at least 20"):
        rendezvous(problem, generations=20, **{**kw, "population": 10})
    with pytest.raises(ValueError, match="chunk .* must be at least 1, got 0"):
        rendezvous(problem, generations=20, **{**kw, "chunk": 0})
    with pytest.raises(ValueError, match="slsqp_every must be non-negative"):
        rendezvous(problem, generations=20, **{**kw, "slsqp_every": -1})


def test_ctrl_c_at_any_moment_leaves_a_chunk_boundary_that_resumes_to_the_uninterrupted_plan(tmp_path):
    # real SIGINTs at staggered moments after the first checkpoint, so that they land in a chunk's
    # generations, in its memetic step (most of a chunk's time here) or in the final stage: each checkpoint
    # holds the end of a whole chunk, and each resumed run ends bit for bit where the uninterrupted one does
    problem = small_problem()
    kw = dict(seed=5, refine_steps=0, **SMALL_RUN)
    full = rendezvous(problem, generations=40, **kw)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # whatever the test runner set
    try:
        for k, delay_s in enumerate(np.linspace(0.0, 0.012, 7)):
            ckpt, done = tmp_path / f"ckpt{k}.npz", threading.Event()

            def interrupt_once_checkpointed():
                while not ckpt.exists():
                    if done.wait(1e-4):
                        return
                if not done.wait(delay_s):
                    os.kill(os.getpid(), signal.SIGINT)

            watcher = threading.Thread(target=interrupt_once_checkpointed)
            watcher.start()
            try:
                with pytest.raises(KeyboardInterrupt):
                    rendezvous(problem, generations=40, checkpoint=ckpt, **kw)
            finally:
                done.set()
                watcher.join()
            generation = int(np.load(ckpt)["generation"])
            assert generation >= SMALL_RUN["chunk"] and generation % SMALL_RUN["chunk"] == 0
            resumed = rendezvous(problem, generations=40, checkpoint=ckpt, resume=True, **kw)
            np.testing.assert_array_equal(resumed.x, full.x)
    finally:
        signal.signal(signal.SIGINT, previous)


def test_sharded_over_two_devices_gives_the_same_answer():
    # memetic gradient steps included: the whole default path must agree to the last bit; the one-device
    # run here, the two-device run in a process with two host devices
    kw = dict(generations=10, seed=7, refine_steps=20, **SMALL_RUN)
    one = rendezvous(small_problem(), **kw)
    code = textwrap.dedent("""
        import jax, numpy as np, json, sys
        sys.path.insert(0, %r)
        from test_rendezvous import small_problem
        from homa_jax.optimize import rendezvous
        assert jax.device_count() == 2
        two = rendezvous(small_problem(), devices=jax.devices(), **%r)
        # a Lambert batch sharded over the devices (explicit sharding: no blocks, no gathering across shards)
        import homa_jax as hj
        from jax.sharding import NamedSharding, PartitionSpec as P
        mesh = jax.make_mesh((2,), ("batch",))
        rng = np.random.default_rng(0)
        r1, r2 = rng.uniform(-3e4, 3e4, (2, 70000, 3))
        tof = rng.uniform(3e3, 3e4, 70000)
        put = lambda x: jax.device_put(x, NamedSharding(mesh, P("batch", *([None] * (x.ndim - 1)))))
        f = jax.jit(lambda a, b, t: hj.lambert(a, b, t, 398600.4418)[0])
        v, v_sh = np.asarray(f(r1, r2, tof)), np.asarray(f(put(r1), put(r2), put(tof)))
        assert np.array_equal(np.isnan(v), np.isnan(v_sh))
        # the same to rounding, which the worst-conditioned of these random geometries amplifies to ~2e-14
        lam = float(np.nanmax(np.linalg.norm(v - v_sh, axis=-1) / np.linalg.norm(v, axis=-1)))
        print(json.dumps({"x": two.x.tolist(), "dv": two.total_dv, "lambert": lam}))
    """ % (str(Path(__file__).parent), kw))
    env = dict(os.environ, XLA_FLAGS=os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert np.array_equal(one.x, np.array(out["x"])), (one.total_dv, out["dv"])
    assert out["lambert"] < 1e-12, out


@pytest.mark.parametrize("change, message", [
    ({"impulses": 1}, "impulses must be an integer >= 2"),
    ({"dv_max_km_s": 0.0}, "impulse limit"),
    ({"horizon_s": -5.0}, "horizon_s must be positive"),
    ({"dv_max_km_s": 0.2}, "too small for any plan of 8 impulses"),
    ({"horizon_s": 600.0}, r"horizon_s 600 s is too short: .* needs at least 1357 s"),
    ({"chaser": {"coe_deg": [3000, 0, 0, 0, 0, 0]}}, "chaser_state0 is 3000.0 km from the centre of earth, inside it"),
    ({"colour": "red"}, "unknown key"),
    ({"chaser": {"coe_deg": [7000, 1.5, 0, 0, 0, 0]}}, "hyperbola"),
    ({"chaser": {"tle": "x"}}, "tle must be two strings"),
    ({"chaser": {"coe_deg": [7000, 0, 0, 0, 0, 0], "satellite": "ISS"}}, "satellite only applies with tle_file"),
    ({"chaser": {"coe_deg": [7000, 0, 0, 0, 0, 0], "case": "iss"}}, "exactly one of"),
    ({"optimizer": {"population": -3}}, "non-negative"),
    ({"dynamics": {"gravty": "J2"}}, r"\[dynamics\]: unknown key\(s\) gravty; allowed: drag, ephemeris, gravity"),
    ({"dynamics": {"gravity": "J9"}}, "gravity must be None, 'J2'..'J6'"),
    ({"dynamics": {"third_bodies": ["pluto"]}}, "choose from 'sun', 'moon'"),
    ({"dynamics": {"drag": {"cd": 2.2}}}, r"\[dynamics.drag\]: unknown key\(s\) cd; allowed: cd_area_over_mass_m2_kg"),
])
def test_bad_scenarios_are_named(change, message):
    d = {**TABLE1, **change}
    with pytest.raises(ValueError, match=message):
        scenario_from_dict(d)


def test_malformed_toml_is_named(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("impulses = = 3\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_scenario(f)


def test_example_scenario_loads_as_table1():
    problem, opt = load_scenario(ROOT / "examples" / "rendezvous_scenario.toml")
    ref, _ = load_scenario(None)
    np.testing.assert_allclose(problem.chaser_state0, ref.chaser_state0, rtol=1e-14)
    np.testing.assert_allclose(problem.target_state0, ref.target_state0, rtol=1e-14)
    assert opt["population"] == 4096


def test_homa_rendezvous_cli_writes_plan(tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(textwrap.dedent("""
        impulses = 3
        horizon_s = 30000.0
        max_revs = 0
        [chaser]
        case = "iss"
        [target]
        coe_deg = [7400.0, 0.01, 52.0, 2.0, 0.0, 40.0]
        [optimizer]
        population = 64
        generations = 5
        refine_steps = 0
        refine_top = 4
        memetic_steps = 20
        chunk = 5
    """))  # the small problem's settings (SMALL_RUN): the same compiled programs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the tiny budget may find no feasible plan
        code = cli.main(["rendezvous", str(scenario), "--out", str(tmp_path / "o"), "--quiet", "--no-figures"])
    out = capsys.readouterr()
    assert code in (0, 1), out.err[-2000:]  # 1 = ran, but the tiny budget found no feasible plan
    plan = json.loads((tmp_path / "o" / "plan.json").read_text())
    assert set(plan) >= {"epoch", "mu_km3_s2", "chaser_state0", "target_state0", "impulses", "total_dv_km_s"}
    assert len(plan["impulses"]) == 3 and "impulse" in out.out
    assert abs(sum(np.linalg.norm(i["dv_km_s"]) for i in plan["impulses"]) - plan["total_dv_km_s"]) < 1e-12
    assert plan["seed"] == 0 and plan["optimizer"]["population"] == 64 and plan["scenario"] == "s"
    for i in plan["impulses"]:  # the RTN components are the same impulse
        assert abs(np.linalg.norm(i["dv_rtn_km_s"]) - np.linalg.norm(i["dv_km_s"])) < 1e-12
    assert (tmp_path / "o" / "plan.csv").read_text().startswith("# s: epoch 2024-01-01T00:00:00Z, frame GCRF")
    chaser, target = (hj.ccsds.read_oem(tmp_path / "o" / f"{name}.oem") for name in ("chaser", "target"))
    times = [i["t_s"] for i in plan["impulses"]]
    starts = [seg.t_s[0] for seg in chaser.segments]  # one coast per segment, split at the burns
    np.testing.assert_allclose(starts, ([0.0] if times[0] > 0 else []) + times[:-1], atol=1e-6)
    if times[0] > 0:
        np.testing.assert_allclose(chaser.states[0], plan["chaser_state0"], rtol=0, atol=0)
    np.testing.assert_allclose(target.states[0], plan["target_state0"], rtol=0, atol=0)
    assert target.t_s[-1] == pytest.approx(times[-1], abs=1e-6) and chaser.epoch == "2024-01-01T00:00:00.000000Z"
    opm = (tmp_path / "o" / "maneuvers.opm").read_text()
    assert opm.count("MAN_EPOCH_IGNITION") == 3 and "REF_FRAME = GCRF" in opm


def test_tle_chaser_and_target_start_from_sgp4_states_at_the_epoch(tmp_path):
    from homa_jax import sgp4

    iridium = get_case("iridium-162").tle
    target = sgp4.from_mean_elements(satnum=90002, epoch="2018-06-26T18:00:00Z", inclination_deg=0.05,
                                     raan_deg=80.0, eccentricity=0.0002, argp_deg=10.0, mean_anomaly_deg=30.0,
                                     mean_motion_rev_day=1.0027, name="GEO TARGET")
    (tmp_path / "targets.tle").write_text(target.to_text())
    (tmp_path / "tle.toml").write_text(
        f'impulses = 4\nhorizon_s = 86400.0\ndv_max_km_s = 2.0\n'
        f'[chaser]\ntle = ["{iridium[0]}", "{iridium[1]}"]\n'
        f'[target]\ntle_file = "targets.tle"\nsatellite = "GEO TARGET"\n')
    problem, _ = load_scenario(tmp_path / "tle.toml")
    assert problem.epoch == target.epoch_iso()  # no epoch given: the later TLE epoch
    expected = sgp4.states(sgp4.load(*iridium), 0.0, since=problem.epoch, frame="gcrf")[0, 0]
    np.testing.assert_allclose(problem.chaser_state0, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(problem.target_state0, sgp4.states(sgp4.load(target), 0.0)[0, 0], atol=1e-9)
    with pytest.warns(UserWarning, match="days from the TLE epoch"):
        scenario_from_dict({**TABLE1, "chaser": {"tle": list(iridium)}})


def test_a_plan_whose_burn_lies_below_the_surface_is_rejected():
    # burn 1 drops the perigee inside the Earth; the coast ends, before that perigee, at r = 6,150 km,
    # where burn 2 starts the final arc: no arc passes its perigee, yet the chaser is underground
    problem = small_problem()
    t1 = 600.0
    after = np.array(hj.kepler(np.asarray(problem.chaser_state0), t1, MU))
    after[3:] -= 1.0 * after[3:] / np.linalg.norm(after[3:])  # 1 km/s retrograde: perigee ~4,100 km
    ts = np.arange(1.0, 3000.0, 1.0)
    radius = np.linalg.norm(np.asarray(hj.kepler(after, ts, MU))[:, :3], axis=1)
    t2 = t1 + ts[np.argmax(radius < 6150.0)]
    t3 = t2 + 2500.0
    x = np.concatenate([[t3 / problem.horizon_s], np.diff([0.0, t1, t2, t3]) / t3, [0.0, -1.0, 0.0]])
    plan = jax.tree_util.tree_map(np.asarray, evaluate(problem, x))
    np.testing.assert_allclose(plan.times, [t1, t2, t3], rtol=1e-12)
    assert plan.radius_violation > problem.r_min_km - 6150.0 - 1.0
    v = verify_plan(problem, plan.times, plan.dv)
    assert v["position_error_km"] < 1e-3  # the plan does reach the target ...
    assert v["min_radius_km"] < 6150.0 and not v["ok"]  # ... through the Earth


def test_j2_plan_of_the_small_problem_meets_the_target_when_flown_by_scipy():
    from conftest import scipy_flight

    problem = dataclasses.replace(small_problem(), dynamics=hj.ForceModel(gravity="J2"))
    result = rendezvous(problem, generations=40, seed=1, refine_steps=300, model_steps=40, **SMALL_RUN)
    assert result.feasible and result.verification["dynamics"] == "J2", result.verification
    assert result.stage["two_body_miss_in_model_km"] > 10.0  # the two-body plan alone does not hold in J2
    chaser, t = np.asarray(problem.chaser_state0), 0.0
    for t_k, dv_k in zip(result.times, result.dv):
        chaser = scipy_flight(chaser[:3], chaser[3:], t_k - t)
        chaser[3:] += dv_k
        t = t_k
    target = scipy_flight(np.asarray(problem.target_state0[:3]), np.asarray(problem.target_state0[3:]), t)
    assert np.linalg.norm(chaser[:3] - target[:3]) < 1e-3 and np.linalg.norm(chaser[3:] - target[3:]) < 1e-6
    # d(total dv)/d(times) through the J2 flights and the shooting, against central differences
    free = np.asarray(problem.free_impulses_rtn(jnp.asarray(result.x)))
    g = np.asarray(grad_total_dv_wrt_times(problem, result.times, free))
    f = lambda t_: float(total_dv_of_times(problem, t_, free))
    h = 1e-2
    fd = np.array([(f(result.times + h * e) - f(result.times - h * e)) / (2 * h) for e in np.eye(problem.impulses)])
    # near the optimum some derivatives are ~1e-8, where the differences carry the rounding of f (a few 1e-14
    # km/s through the flights and the shooting, measured here) divided by h
    noise = max(abs(f(result.times + d) - f(result.times)) for d in (1e-9, -1e-9, 2e-9, -2e-9))
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=max(1e-7 * np.abs(g).max(), 2 * noise / h))


def test_a_model_with_tabulated_terms_takes_its_gradient_steps_in_its_zonal_part_and_holds_in_itself(caplog):
    from homa_jax.optimize.perturbed import gradient_model

    model = hj.ForceModel(gravity="J2", third_bodies=("sun", "moon"), table_span_days=(0.0, 1.0))
    problem = dataclasses.replace(small_problem(), dynamics=model)
    result = rendezvous(problem, generations=40, seed=1, refine_steps=300, model_steps=40, **SMALL_RUN)
    assert result.stage["gradient_dynamics"] == "J2"
    assert result.feasible and result.verification["dynamics"] == "J2 + sun + moon", result.verification
    assert result.verification["position_error_km"] < 1e-3 and result.verification["miss_tolerance_km"] == 1e-3
    # flown in J2 alone the same plan misses: the Sun and the Moon were in the final shooting
    in_j2 = verify_plan(dataclasses.replace(problem, dynamics=gradient_model(model)), result.times, result.dv)
    assert in_j2["position_error_km"] > 1e-3 and not in_j2["ok"], in_j2
    # at another epoch the same programs run with that epoch's tables as arguments: nothing compiles, and
    # the plan holds in that epoch's model, where the first plan misses
    later = dataclasses.replace(problem, epoch="2024-09-15T06:00:00Z")
    with jax.log_compiles(), caplog.at_level(logging.WARNING, logger="jax"):
        caplog.clear()
        moved = rendezvous(later, generations=40, seed=1, refine_steps=300, model_steps=40, **SMALL_RUN)
        assert not [r.getMessage() for r in caplog.records if "Compiling" in r.getMessage()]
    assert moved.feasible and moved.verification["position_error_km"] < 1e-3, moved.verification
    assert verify_plan(later, result.times, result.dv)["position_error_km"] > 1e-3

    full = hj.ForceModel(gravity=(4, 4), srp=hj.dynamics.SolarRadiationPressure(0.015), table_span_days=(0.0, 1.0))
    assert gradient_model(full).gravity == "J2" and gradient_model(full).srp is None
    assert gradient_model(hj.ForceModel(third_bodies=("moon",))).gravity is None
    assert gradient_model(hj.ForceModel(gravity="J4")) == hj.ForceModel(gravity="J4")
    sunless = dataclasses.replace(full, srp=hj.dynamics.SolarRadiationPressure(0.015, shadow=False))
    tolerance = lambda m: verify_plan(dataclasses.replace(problem, dynamics=m), result.times, result.dv,
                                      result.flight)["miss_tolerance_km"]
    assert (tolerance(full), tolerance(sunless)) == (1e-2, 1e-3)  # 10 m where the shadow is on


def test_dynamics_shortcuts_and_the_epoch_of_the_model():
    problem, _ = load_scenario(None, dynamics="j2")
    assert problem.dynamics.gravity == "J2" and problem.dynamics.epoch == problem.epoch
    assert problem.dynamics.table_span_days[1] >= problem.horizon_s / 86400.0
    assert load_scenario(None, dynamics="two-body")[0].dynamics == "two-body"
    with pytest.raises(ValueError, match="choose from two-body, j2, full"):
        load_scenario(None, dynamics="j4")
    with pytest.raises(ValueError, match="dynamics must be"):
        RendezvousProblem(problem.chaser_state0, problem.target_state0, dynamics="j2")
