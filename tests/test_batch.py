"""Batched fixed-step propagation: accuracy against the adaptive propagator, lanes that fail, gradients."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import homa_jax as hj
from homa_jax import Status, propagate_batch

OK, IMPACT, NON_FINITE, MAX_STEPS = Status.OK, Status.IMPACT, Status.NON_FINITE, Status.MAX_STEPS

ONE_MM = 1e-6  # km
MU = hj.EARTH.mu


def leo_population(n, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.uniform(6800.0, 8000.0, n)
    e = np.minimum(rng.uniform(0.0, 0.05, n), 1 - 6578.0 / a)
    coe = np.stack([a, e, rng.uniform(0, np.pi, n), *rng.uniform(0, 2 * np.pi, (3, n))], -1)
    return np.asarray(hj.coe_to_rv(coe, MU))


@pytest.mark.parametrize("scheme, step_s", [("rk8", 60.0), ("adams10", 40.0), ("stormer12", 60.0)])
def test_j2_population_matches_the_adaptive_propagator_within_a_millimetre(scheme, step_s):
    x0 = leo_population(48)
    model = hj.ForceModel(gravity="J2")
    res = propagate_batch(x0, 86400.0, model, step_s=step_s, save_every=int(21600 / step_s), scheme=scheme)
    assert res.states.shape == (48, 5, 6) and np.all(np.asarray(res.status) == OK)
    ref = np.asarray(hj.propagate(x0, np.array([0.0, 86400.0]), model, rtol=1e-13, atol=1e-13))[:, -1]
    miss = np.linalg.norm(np.asarray(res.states[:, -1, :3]) - ref[:, :3], axis=-1)
    assert miss.max() < ONE_MM, miss.max()
    # the generic (N, 6) path, used for every other model, agrees with the fast one (closed-form J2 there,
    # the gradient of the potential here: round-off differences grow to micrometres over a day); Stormer
    # takes no velocity-dependent term, so there Neptune's pull (a few nanometres on a LEO in a day) does it
    generic = {"third_bodies": ("neptune",)} if scheme == "stormer12" else {"extra": (lambda t, s: 0.0 * s[..., :3],)}
    shifted = hj.ForceModel(gravity="J2", **generic)
    other = propagate_batch(x0[:8], 86400.0, shifted, step_s=step_s, save_every=int(86400 / step_s), scheme=scheme)
    np.testing.assert_allclose(np.asarray(other.states[:, -1]), np.asarray(res.states[:8, -1]), rtol=0, atol=0.1 * ONE_MM)


@pytest.mark.parametrize("scheme", ["rk8", "adams10", "stormer12"])
def test_failing_lanes_are_flagged_and_do_not_touch_the_others(scheme):
    x0 = leo_population(16, seed=3)
    radial = np.array([7000.0, 0.0, 0.0, -1.0, 0.3, 0.0])            # falls into the Earth
    broken = np.array([np.nan, 0.0, 0.0, 0.0, 7.5, 0.0])
    batch = np.concatenate([x0[:8], radial[None], x0[8:], broken[None]])
    model = hj.ForceModel()
    res = propagate_batch(batch, 6000.0, model, step_s=30.0, save_every=20, scheme=scheme)
    with pytest.raises(ValueError, match=r"2 of 18 lanes stopped early: impact \(lane 8\); non-finite \(lane 17\)"):
        propagate_batch(batch, 6000.0, model, step_s=30.0, save_every=20, scheme=scheme, strict=True)
    # the same batch with healthy orbits in place of the bad lanes: same shape, same places, so the same
    # arithmetic (XLA's rounding may differ between batch shapes, which is not what this checks)
    healthy = batch.copy()
    healthy[[8, -1]] = x0[:2]
    clean = propagate_batch(healthy, 6000.0, model, step_s=30.0, save_every=20, scheme=scheme)
    status = np.asarray(res.status)
    assert status[8] == IMPACT and status[-1] == NON_FINITE
    assert np.all(status[[*range(8), *range(9, 17)]] == OK)
    keep = [*range(8), *range(9, 17)]
    np.testing.assert_array_equal(np.asarray(res.states)[keep], np.asarray(clean.states)[keep])
    # the impact time agrees with Kepler's (radius = Earth radius) to a fraction of a step
    ts = np.linspace(0.0, 6000.0, 60001)
    r = np.linalg.norm(np.asarray(hj.kepler(radial, ts, MU))[:, :3], axis=-1)
    t_hit = ts[np.argmax(r < hj.EARTH.radius)]
    assert abs(float(res.event_t_s[8]) - t_hit) < 5.0
    # frozen at its last state above the surface, velocity included (Stormer rebuilds it from its history)
    t_last = np.floor(float(res.event_t_s[8]) / 30.0) * 30.0
    frozen = np.asarray(res.states)[8, -1]
    np.testing.assert_allclose(frozen, np.asarray(hj.kepler(radial, t_last, MU)), rtol=0, atol=1e-6)
    # a batch whose lanes all fall stops stepping once the last has fallen: the same outputs, frozen
    falling = propagate_batch(np.stack([radial, radial * [1, 1, 1, 1.1, 1, 1]]), 6000.0, model, step_s=30.0,
                              save_every=20, scheme=scheme)
    assert list(np.asarray(falling.status)) == [IMPACT, IMPACT]
    assert float(falling.event_t_s[0]) == pytest.approx(float(res.event_t_s[8]), abs=1e-9)
    np.testing.assert_allclose(np.asarray(falling.states[0]), np.asarray(res.states[8]), rtol=0, atol=1e-9)
    if scheme != "rk8":  # launched upwards from just above the surface: its start, taken backwards, fails
        launch = np.array([hj.EARTH.radius + 5.0, 0.0, 0.0, 2.0, 7.0, 0.0])
        pair = np.stack([x0[0], launch])
        out = propagate_batch(pair, 1800.0, model, step_s=30.0, save_every=10, scheme=scheme)
        by_rk8 = propagate_batch(launch[None], 1800.0, model, step_s=30.0, save_every=10)
        # from Python the lane is flown by RK8 instead, to its fall back to the surface
        assert list(np.asarray(out.status)) == [OK, IMPACT]
        assert float(out.event_t_s[1]) == float(by_rk8.event_t_s[0]) > 1700.0
        np.testing.assert_allclose(np.asarray(out.states[1]), np.asarray(by_rk8.states[0]), rtol=0, atol=1e-9)
        # under the caller's jit it stays flagged at t = 0
        traced = jax.jit(lambda x: propagate_batch(x, 1800.0, model, step_s=30.0, save_every=10, scheme=scheme))(pair)
        assert list(np.asarray(traced.status)) == [OK, NON_FINITE] and float(traced.event_t_s[1]) == 0.0


def test_unknown_scheme_is_refused():
    with pytest.raises(ValueError, match="scheme must be one of"):
        propagate_batch(leo_population(1), 60.0, scheme="rk4")
    drag = hj.ForceModel(gravity="J2", drag=hj.dynamics.Drag(0.01))
    with pytest.raises(ValueError, match="scheme='stormer12' needs accelerations of the position alone"):
        propagate_batch(leo_population(1), 60.0, drag, scheme="stormer12")


@pytest.mark.parametrize("scheme", ["rk8", "stormer12"])
def test_state_transition_matrix_through_the_batch_matches_kepler(scheme):
    x0 = leo_population(3, seed=5)

    def final(x):
        return propagate_batch(x, 3000.0, hj.ForceModel(), step_s=30.0, save_every=100, scheme=scheme).states[:, -1]

    jac = jax.jit(jax.jacfwd(lambda x: final(x).ravel()))(jnp.asarray(x0)).reshape(3, 6, 3, 6)
    stms = jax.jit(jax.vmap(jax.jacfwd(lambda x: hj.kepler(x, 3000.0, MU))))(jnp.asarray(x0))
    for i in range(3):
        np.testing.assert_allclose(np.asarray(jac[i, :, i, :]), np.asarray(stms[i]), rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("scheme", ["rk8", "adams10", "stormer12"])
def test_reverse_mode_through_the_batch_gives_each_lanes_kepler_gradient(scheme):
    # jax.grad of a scalar of the whole batch, the lanes in two classes of steps (a GEO lane takes longer
    # steps): lane i's gradient is w_i . (its state transition matrix), Kepler's, whatever its class
    x0 = np.concatenate([leo_population(3, seed=6), np.asarray(hj.coe_to_rv([42164.0, 0.001, 0.1, 0, 0, 1], MU))[None]])
    steps = np.array([30.0, 30.0, 30.0, 240.0])
    w = np.random.default_rng(2).normal(size=(4, 6))

    def loss(x):
        final = propagate_batch(x, 3000.0, hj.ForceModel(), step_s=steps, save_every=25, scheme=scheme).states[:, -1]
        return jnp.sum(w * final)

    grad = np.asarray(jax.jit(jax.grad(loss))(jnp.asarray(x0)))
    stms = np.asarray(jax.jit(jax.vmap(jax.jacfwd(lambda x: hj.kepler(x, 3000.0, MU))))(jnp.asarray(x0)))
    np.testing.assert_allclose(grad, np.einsum("ni,nij->nj", w, stms), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(grad, np.asarray(jax.grad(loss)(jnp.asarray(x0))), rtol=1e-12)  # not jitted


def test_reverse_mode_with_respect_to_per_lane_and_shared_coefficients_matches_the_propagator():
    # d/dB of a scalar of the batch, one ballistic coefficient per lane, against each lane's reverse-mode
    # derivative through `propagate` (itself checked against central differences above); a coefficient shared
    # by all lanes gets the sum of theirs
    coe = np.array([[6778.0, 0.001, 0.9, 0.3, 0.5, 0.1], [6800.0, 0.002, 0.2, 1.3, 0.5, 2.0],
                    [6900.0, 0.0, 1.6, 0.0, 0.0, 4.0]])
    x0 = np.asarray(hj.coe_to_rv(coe, MU))
    model = hj.ForceModel(drag=hj.Drag(0.01, density="exponential"), epoch="2024-01-01T00:00:00Z")
    w = np.random.default_rng(3).normal(size=(3, 6))

    def loss(b):
        out = propagate_batch(x0, 5400.0, model, step_s=60.0, save_every=90, scheme="adams10",
                              params={"cd_area_over_mass_m2_kg": b})
        return jnp.sum(w * out.states[:, -1])

    def lane_final(x, b):
        return hj.propagate(x, np.array([0.0, 5400.0]), model, params={"cd_area_over_mass_m2_kg": b}, step_s=60.0)[-1]

    b0 = jnp.array([0.005, 0.01, 0.02])
    jac = np.asarray(jax.jit(jax.vmap(jax.jacrev(lane_final, argnums=1)))(jnp.asarray(x0), b0))  # (3, 6)
    per_lane = np.asarray(jax.grad(loss)(b0))
    np.testing.assert_allclose(per_lane, np.sum(w * jac, axis=1), rtol=1e-6)
    shared, at_shared = float(jax.grad(loss)(0.01)), np.asarray(jax.grad(loss)(jnp.full(3, 0.01)))
    assert shared == pytest.approx(at_shared.sum(), rel=1e-12)


def test_forward_mode_with_respect_to_the_models_tables_matches_differences():
    # a model's tables are arguments too: d(final state)/d(C20) of a (2, 0) field by jax.jvp, against
    # central differences of batches run from Python with that coefficient moved
    x0 = leo_population(2, seed=8)
    model = hj.ForceModel(gravity=(2, 0), table_span_days=(-0.1, 0.2))
    leaves, tree = jax.tree_util.tree_flatten(model)
    c = leaves[0]  # the field's C coefficients (3, 1)
    bump = np.zeros_like(c)
    bump[2, 0] = 1.0

    def final(c_new, scheme):
        m = jax.tree_util.tree_unflatten(tree, [c_new, *leaves[1:]])
        return propagate_batch(x0, 3000.0, m, step_s=30.0, save_every=100, scheme=scheme).states[:, -1]

    h = 1e-6 * abs(c[2, 0])
    for scheme in ("rk8", "adams10"):
        tangent = np.asarray(jax.jvp(lambda c_: final(c_, scheme), (c,), (bump,))[1])
        fd = (np.asarray(final(c + h * bump, scheme)) - np.asarray(final(c - h * bump, scheme))) / (2 * h)
        np.testing.assert_allclose(tangent, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())


def test_adaptive_propagation_with_an_impact_event_reports_each_lane():
    from homa_jax import propagate_with_events

    circular = np.array([7000.0, 0.0, 0.0, 0.0, 7.546, 0.0])
    radial = np.array([7000.0, 0.0, 0.0, -1.0, 0.3, 0.0])
    ts = np.linspace(0.0, 6000.0, 7)
    res = propagate_with_events(np.stack([circular, radial]), ts, hj.ForceModel())
    assert list(np.asarray(res.status)) == [OK, IMPACT]
    # the event time is Kepler's time of reaching the Earth's radius, to a millisecond
    t_hit = float(res.event_t_s[1])
    r_hit = np.linalg.norm(np.asarray(hj.kepler(radial, t_hit, MU))[:3])
    assert abs(r_hit - hj.EARTH.radius) < 1e-6 and np.isinf(float(res.event_t_s[0]))
    # later outputs hold the state at the event; the healthy lane equals plain `propagate`
    states = np.asarray(res.states)
    np.testing.assert_allclose(np.linalg.norm(states[1, 1:, :3], axis=-1), hj.EARTH.radius, atol=1e-6)
    np.testing.assert_array_equal(states[0], np.asarray(hj.propagate(circular, ts, hj.ForceModel())))
    # a lane that runs out of steps says so and does not stop the other
    short = propagate_with_events(np.stack([circular, radial]), ts, hj.ForceModel(), max_steps=20)
    assert list(np.asarray(short.status)) == [MAX_STEPS, IMPACT]


def test_gradient_wrt_ballistic_coefficient_matches_central_differences_and_per_lane_values():
    """d(final state)/d(Cd A/m) through `propagate` (reverse mode) against central differences, and the batch
    with one ballistic coefficient per lane."""
    x0 = np.asarray(hj.coe_to_rv(np.array([6778.0, 0.001, 0.9, 0.3, 0.5, 0.1]), MU))
    model = hj.ForceModel(drag=hj.Drag(0.01, density="exponential"), epoch="2024-01-01T00:00:00Z")
    ts = np.array([0.0, 5400.0])

    def final(b):
        return hj.propagate(x0, ts, model, params={"cd_area_over_mass_m2_kg": b}, step_s=60.0)[-1]

    b0, h = 0.01, 1e-4
    jac = np.asarray(jax.jit(jax.jacrev(final))(b0))
    fd = (np.asarray(final(b0 + h)) - np.asarray(final(b0 - h))) / (2 * h)
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
    # drag is small here, so its effect is nearly linear in B: B dx/dB ~ x(B) - x(0) (a check of size
    # independent of the differentiation)
    effect = np.asarray(final(b0)) - np.asarray(final(0.0))
    np.testing.assert_allclose(b0 * jac[:3], effect[:3], rtol=0.02)

    # the batch with one coefficient per lane: lanes at B0 +- h give the same derivative by differences,
    # the lane at B0 the same state, and a lane does not feel the others' coefficients
    def batch_final(b):
        return np.asarray(propagate_batch(np.stack([x0] * 3), 5400.0, model, step_s=60.0, save_every=90,
                                          params={"cd_area_over_mass_m2_kg": np.asarray(b)}).states[:, -1])

    lanes = batch_final([b0 + h, b0 - h, b0])
    np.testing.assert_allclose((lanes[0] - lanes[1]) / (2 * h), jac, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
    np.testing.assert_allclose(lanes[2], np.asarray(final(b0)), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(batch_final([b0, b0, b0])[2], lanes[2])


def test_traced_parameters_the_model_cannot_use_are_refused():
    x0 = leo_population(1)
    with pytest.raises(ValueError, match="unknown names"):
        hj.propagate(x0, [0.0, 60.0], hj.ForceModel(drag=hj.Drag(0.01)), params={"cd": 1.0})
    with pytest.raises(ValueError, match="has no drag"):
        propagate_batch(x0, 60.0, hj.ForceModel(), params={"cd_area_over_mass_m2_kg": 0.01})


def test_batch_sizes_from_python_share_padded_programs(caplog):
    # 33 to 40 lanes all run the program padded to 40 lanes; each result is cut back to its own lanes
    x0 = leo_population(40, seed=11)
    model = hj.ForceModel()
    with jax.log_compiles(True), caplog.at_level("WARNING"):
        out = [propagate_batch(x0[:n], 600.0, model, step_s=60.0, save_every=10) for n in (33, 36, 40)]
    compiles = [r for r in caplog.records if "Compiling" in r.getMessage() and "jit(run)" in r.getMessage()]
    assert len(compiles) == 1, [r.getMessage()[:100] for r in compiles]
    for n, res in zip((33, 36, 40), out):
        assert res.states.shape == (n, 2, 6) and res.status.shape == (n,) and res.event_t_s.shape == (n,)
        np.testing.assert_array_equal(np.asarray(res.states), np.asarray(out[-1].states)[:n])


def test_a_large_batch_runs_in_parts_on_threads_with_the_same_result_for_any_number():
    # 1,100 lanes: parts of equal size (the last padded), each a call of one compiled program; the parts
    # depend on the batch size and the machine alone, so 1 to 3 threads give the same bits, and a J2 lane with
    # drag per lane sees its own coefficient wherever it falls
    x0 = leo_population(1100, seed=3)
    model = hj.ForceModel(gravity="J2", drag=hj.Drag(0.01), epoch="2024-01-01T00:00:00Z", table_span_days=(-0.1, 0.1))
    b = np.linspace(0.0, 0.02, 1100)
    runs = [propagate_batch(x0, 600.0, model, step_s=60.0, save_every=10, params={"cd_area_over_mass_m2_kg": b},
                            threads=t) for t in (1, 2, 3)]
    for r in runs[1:]:
        for a, c in zip(runs[0][1:], r[1:]):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(c))
    assert runs[0].states.shape == (1100, 2, 6) and np.all(np.asarray(runs[0].status) == 0)
    lane = 1000  # in the last part
    alone = propagate_batch(x0[lane:lane + 1], 600.0, model, step_s=60.0, save_every=10,
                            params={"cd_area_over_mass_m2_kg": b[lane:lane + 1]})
    np.testing.assert_allclose(np.asarray(alone.states[0]), np.asarray(runs[0].states[lane]), rtol=1e-13, atol=1e-12)
    with pytest.raises(ValueError, match="threads must be a positive integer"):
        propagate_batch(x0[:2], 600.0, model, threads=0)


@pytest.mark.parametrize("scheme, step_s", [("rk8", 60.0), ("adams10", 40.0), ("stormer12", 60.0)])
def test_outputs_at_every_step_are_the_states_of_those_steps(scheme, step_s):
    # each output lands in its own slot of the result: every step's state is Kepler's at that time, and every
    # tenth is the state that outputs every tenth step give (a lane that stopped included)
    radial = np.array([7000.0, 0.0, 0.0, -1.0, 0.3, 0.0])  # falls into the Earth within the hour
    x0 = np.concatenate([leo_population(5, seed=4), radial[None]])
    model = hj.ForceModel()
    every = propagate_batch(x0, 3600.0, model, step_s=step_s, scheme=scheme)
    tenth = propagate_batch(x0, 3600.0, model, step_s=step_s, save_every=10, scheme=scheme)
    t = np.asarray(every.t_s)
    assert every.states.shape == (6, len(t), 6) and len(t) == int(3600.0 / step_s) + 1
    np.testing.assert_allclose(np.asarray(every.states)[:5], np.asarray(hj.kepler(x0[:5, None], t, MU)),
                               rtol=0, atol=ONE_MM)
    np.testing.assert_allclose(np.asarray(every.states)[:, ::10], np.asarray(tenth.states), rtol=0, atol=1e-9)
    assert list(np.asarray(every.status)) == [OK] * 5 + [IMPACT]


def test_host_arrays_sit_on_64_byte_bounds():
    for shape, dtype in (((3,), np.int32), ((1000, 7, 6), np.float64), ((5, 3), np.float32)):
        a = hj.compiled.host_array(shape, dtype)
        assert a.shape == shape and a.dtype == dtype and a.flags.writeable and a.ctypes.data % 64 == 0


def mixed_population(n, seed=0):
    """LEO, MEO (GPS-like) and GEO lanes, interleaved."""
    rng = np.random.default_rng(seed)
    a = np.resize([7000.0, 26560.0, 42164.0], n) + rng.uniform(-200.0, 200.0, n)
    coe = np.stack([a, rng.uniform(0.0, 0.01, n), rng.uniform(0, np.pi, n), *rng.uniform(0, 2 * np.pi, (3, n))], -1)
    return np.asarray(hj.coe_to_rv(coe, MU)), a


@pytest.mark.parametrize("scheme", ["rk8", "adams10", "stormer12"])
def test_per_lane_steps_meet_the_reference_with_far_fewer_steps_on_high_orbits(scheme):
    # steps that grow with the orbital period: GEO lanes take about a twentieth of the LEO lanes' steps;
    # every lane still meets the adaptive J2 reference within a millimetre, in its own place
    x0, a = mixed_population(12)
    model = hj.ForceModel(gravity="J2")
    leo = 40.0
    steps = leo * (a / 7000.0) ** 1.5
    res = propagate_batch(x0, 86400.0, model, step_s=steps, save_every=4, scheme=scheme)
    ref = np.asarray(hj.propagate(x0, np.asarray(res.t_s), model, rtol=1e-13, atol=1e-13))
    assert res.states.shape == ref.shape and np.all(np.asarray(res.status) == OK)
    miss = np.linalg.norm(np.asarray(res.states[..., :3]) - ref[..., :3], axis=-1)
    assert miss.max() < ONE_MM, miss.max(axis=1)
    # the output grid: every 4 steps of the longest step (a GEO lane's), the span in whole steps
    h = 86400.0 / np.ceil(86400.0 / steps.max() / 4) / 4
    np.testing.assert_allclose(np.asarray(res.t_s), 4 * h * np.arange(len(res.t_s)), rtol=1e-15)
    assert h <= steps.max() and res.t_s[-1] == pytest.approx(86400.0, rel=1e-15)
    # under the caller's jit, one call per class of steps (unpadded: other shapes, so round-off that grows to
    # micrometres over the day), scattered back to the same places (a misplaced lane would be thousands of km off)
    traced = jax.jit(lambda x: propagate_batch(x, 86400.0, model, step_s=steps, save_every=4, scheme=scheme).states)(x0)
    np.testing.assert_allclose(np.asarray(traced), np.asarray(res.states), rtol=0, atol=0.01 * ONE_MM)


def test_step_classes_are_the_least_work_of_every_grouping():
    # each lane's steps per output: lanes grouped 16 needs an octave, then groups in classes of neighbouring
    # needs, each taking the most its lanes need; here every grouping is tried, its work counted by the parts' plan
    from itertools import combinations

    from homa_jax.dynamics.batch import _part_plan, _step_classes
    rng = np.random.default_rng(3)
    for n, low, high in ((1, 30.0, 30.0), (40, 50.0, 120.0), (2000, 21.0, 30.0), (5000, 4.0, 6.0), (900, 25.0, 40.0)):
        steps = np.exp(rng.uniform(np.log(low), np.log(high), n))
        per_output = _step_classes(600.0, steps, "stormer12")
        need = np.ceil(600.0 / steps - 1e-9).astype(int)
        grain = 2 ** np.maximum(np.floor(np.log2(need)).astype(int) - 4, 0)
        values, group, lanes = np.unique(-(-need // grain) * grain, return_inverse=True, return_counts=True)
        top = np.array([need[group == g].max() for g in range(len(values))])
        assert len(values) <= 13 and np.all(per_output >= need)

        def work(cuts):  # classes of groups i..j-1 for consecutive cuts, each taking its greatest need
            edges = [0, *cuts, len(values)]
            return sum(top[j - 1] * _part_plan(int(lanes[i:j].sum()), "stormer12", 1)[1]
                       for i, j in zip(edges, edges[1:]))
        least = min(work(cuts) for k in range(len(values)) for cuts in combinations(range(1, len(values)), k))
        classes, members = np.unique(per_output, return_counts=True)
        assert sum(c * _part_plan(int(m), "stormer12", 1)[1] for c, m in zip(classes, members)) == least
        # a class holds neighbouring counts: the lanes sorted by need are sorted by class
        assert np.all(np.diff(per_output[np.argsort(need, kind="stable")]) >= 0)


def test_per_lane_steps_are_checked():
    x0, _ = mixed_population(3)
    with pytest.raises(ValueError, match=r"step_s must be a number or one per lane \(3,\)"):
        propagate_batch(x0, 600.0, step_s=np.ones(2))
    with pytest.raises(ValueError, match="step_s must be positive"):
        propagate_batch(x0, 600.0, step_s=np.array([60.0, 0.0, 60.0]))
