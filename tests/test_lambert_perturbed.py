"""`hj.lambert_perturbed` against scipy shooting (DOP853 at rtol 1e-12 with its own J2 field, conftest.py)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import root

import homa_jax as hj
from conftest import ONE_MM, scipy_flight
from homa_jax.dynamics.kepler import arc_min_radius, kepler

MU = hj.EARTH.mu
MODEL = hj.ForceModel(gravity="J2")
STEPS = 256  # one compiled program for every call here: arcs up to 20,000 s in steps under 80 s
TOL_KM = 1e-7  # a tenth of a millimetre in our own flights, where scipy checks them to a millimetre


def lowest_radius(r1, v1, tof):
    """The lowest radius (km) of the two-body arc from (r1, v1) over tof."""
    start = np.concatenate([r1, v1], -1)
    return np.asarray(arc_min_radius(start, tof, MU, kepler(start, tof, MU)))


def transfers(n, seed=1, tof=None):
    """n random arcs from LEO whose two-body solutions stay above the Earth (arcs through it are IMPACT);
    with tof (n,), those times of flight in that order."""
    rng = np.random.default_rng(seed)
    m = 16 * n
    def orbit(a_lo, a_hi, e_hi):
        return np.stack([rng.uniform(a_lo, a_hi, m), rng.uniform(0, e_hi, m), rng.uniform(0, 1.5, m),
                         *rng.uniform(0, 2 * np.pi, (3, m))], axis=1)
    r1 = np.asarray(hj.coe_to_rv(orbit(6800, 8000, 0.05), MU))[:, :3]
    r2 = np.asarray(hj.coe_to_rv(orbit(7000, 26000, 0.1), MU))[:, :3]
    # with tof, the candidates for arc k are at k, k + n, k + 2n, ...
    times = rng.uniform(2000.0, 20000.0, m) if tof is None else np.tile(tof, 16)
    lowest = lowest_radius(r1, np.asarray(hj.lambert(r1, r2, times, MU)[0]), times)
    clear = np.nan_to_num(lowest, nan=0.0) > hj.EARTH.radius
    if tof is None:
        keep = np.flatnonzero(clear)[:n]
    else:
        keep = np.array([k + n * np.flatnonzero(clear[k::n])[0] for k in range(n)])
    assert keep.size == n
    return r1[keep], r2[keep], times[keep]


def test_against_scipy_shooting_in_j2():
    r1, r2, tof = transfers(5)
    v1, v2, status = (np.asarray(a) for a in hj.lambert_perturbed(r1, r2, tof, MODEL, steps=STEPS, tol_km=TOL_KM))
    assert np.all(status == hj.Status.OK)
    two_body, _ = hj.lambert(r1, r2, tof, MU)
    for i in range(len(tof)):
        y = scipy_flight(r1[i], v1[i], tof[i])
        assert np.linalg.norm(y[:3] - r2[i]) < ONE_MM  # our v1 flown by scipy reaches r2
        assert np.linalg.norm(y[3:] - v2[i]) < 1e-9    # and arrives with our v2 (1 mm/s is 1e-6)
        ref = root(lambda v: scipy_flight(r1[i], v, tof[i])[:3] - r2[i], v1[i], tol=1e-13).x
        assert np.linalg.norm(ref - v1[i]) < 1e-10
        assert np.linalg.norm(two_body[i] - v1[i]) > 1e-4  # J2 matters here: not the two-body answer


def test_a_newton_step_that_overshoots_is_cut_back():
    # day-long transfers on e = 0.7-0.85 orbits whose perigee clears the Earth by 200-300 km: from the
    # two-body start a full Newton step puts the arc thousands of km further off (J2 at the perigee pass),
    # and without the line search these lanes were NOT_CONVERGED after 12 steps
    # (five lanes: the padded size of the scipy test's five, whose compiled programs this reuses)
    r1 = np.array([[5376.215, 5050.082, 1876.82], [-2566.346, -7420.003, 7.109], [5603.363, 5643.202, -572.237],
                   [4007.2, 6875.033, 31.4], [-5950.094, 3897.565, -293.222]])
    r2 = np.array([[5506.253, -1496.433, -6172.829], [-11627.797, -4048.745, -229.799], [5294.703, 4703.32, -3151.939],
                   [9230.826, -5336.114, -689.75], [1593.383, 8954.289, 2749.09]])
    tof = np.array([85938.3, 79602.3, 49650.2, 82358.1, 81021.9])
    v1, _, status = (np.asarray(a) for a in hj.lambert_perturbed(r1, r2, tof, MODEL, step_s=60.0,
                                                                        tol_km=TOL_KM))
    assert np.all(status == hj.Status.OK)
    for i in range(len(tof)):  # scipy's own error on these arcs is about 3 mm at rtol 1e-12
        y = scipy_flight(r1[i], v1[i], tof[i], rtol=1e-13)
        assert np.linalg.norm(y[:3] - r2[i]) < ONE_MM


def test_derivatives_against_central_differences():
    r1, r2, tof = transfers(3, seed=2)
    w = jnp.arange(1.0, 4.0)
    def f(r1_, tof_):
        v1, v2, _ = hj.lambert_perturbed(r1_, r2, tof_, MODEL, steps=STEPS)
        return jnp.sum(v1 * w) + jnp.sum(v2 * w[::-1])
    g_r1, g_tof = jax.jit(jax.grad(f, argnums=(0, 1)))(jnp.asarray(r1), jnp.asarray(tof))
    f_jit = jax.jit(f)
    f_np = lambda a, b: float(f_jit(a, b))
    h_t, h_r = 1e-2, 1e-3
    fd_tof = [(f_np(r1, tof + h_t * e) - f_np(r1, tof - h_t * e)) / (2 * h_t) for e in np.eye(3)]
    np.testing.assert_allclose(g_tof, fd_tof, rtol=1e-5, atol=1e-10)
    e = np.zeros_like(r1)
    e[1, 2] = h_r
    np.testing.assert_allclose(g_r1[1, 2], (f_np(r1 + e, tof) - f_np(r1 - e, tof)) / (2 * h_r), rtol=1e-5)


def test_status_and_bad_input():
    # Der II (REFERENCES.md): no 1-revolution solution in 5 h; one lane must not hold up the others; the
    # third lane's 1-revolution arc passes through the Earth: converged, but no transfer
    r1 = np.array([[22592.145603, -1599.915239, -19783.950506], [7000.0, 0.0, 0.0], [7000.0, 0.0, 0.0]])
    r2 = np.array([[1922.067697, 4054.157051, -8925.727465], [0.0, -8000.0, 100.0], [0.0, 8000.0, 100.0]])
    v1, _, status = hj.lambert_perturbed(r1, r2, np.full(3, 5 * 3600.0), MODEL, revs=1, steps=STEPS)
    assert list(np.asarray(status)) == [hj.Status.NO_GUESS, hj.Status.OK, hj.Status.IMPACT]
    assert np.all(np.isnan(v1[0])) and np.all(np.isfinite(v1[1])) and np.all(np.isnan(v1[2]))
    assert lowest_radius(r1[2], np.asarray(hj.lambert(r1[2], r2[2], 5 * 3600.0, MU, revs=1)[0]), 5 * 3600.0) \
        < hj.EARTH.radius
    for kwargs, message in (({"tof": -1.0}, "tof must be positive"), ({"r1": np.zeros(3)}, "r1 must be non-zero"),
                            ({"r2": np.ones(4)}, "r2"), ({"model": "j2"}, "model must be")):
        args = {"r1": r1[1], "r2": r2[1], "tof": 3000.0, "model": MODEL, **kwargs}
        with pytest.raises(ValueError, match=message):
            hj.lambert_perturbed(**args)


def test_parts_and_rounds_from_python_give_the_traced_solution():
    # 200 lanes: two parts of 128, later rounds gathered; under jit the same iteration runs on all lanes
    r1, r2, tof = transfers(200, seed=3)
    v1, v2, status = (np.asarray(a) for a in hj.lambert_perturbed(r1, r2, tof, MODEL, steps=STEPS, tol_km=TOL_KM))
    traced = jax.jit(lambda a, b, c: hj.lambert_perturbed(a, b, c, MODEL, steps=STEPS, tol_km=TOL_KM))
    w1, w2, status_jit = (np.asarray(a) for a in traced(r1, r2, tof))
    np.testing.assert_array_equal(status, status_jit)
    assert np.sum(status == hj.Status.OK) >= 195
    ok = status == hj.Status.OK
    np.testing.assert_allclose(v1[ok], w1[ok], rtol=0, atol=1e-12)
    np.testing.assert_allclose(v2[ok], w2[ok], rtol=0, atol=1e-12)
    # and they are solutions: flown by scipy they reach r2 (orbits clear of the Earth: fixed steps through a
    # perigee deep inside it are not accurate, and such arcs are no transfers)
    a, e = np.asarray(hj.rv_to_coe(np.concatenate([r1, np.where(ok[:, None], v1, 1.0)], 1), MU))[:, :2].T
    clear = np.flatnonzero(ok & (a * (1 - e) > hj.EARTH.radius))
    assert clear.size >= 30
    for k in clear[::6]:
        assert np.linalg.norm(scipy_flight(r1[k], v1[k], tof[k])[:3] - r2[k]) < ONE_MM


def test_by_default_each_lane_takes_the_steps_its_own_arc_needs():
    # steps in Sundman's variable s (dt = |r| ds / sqrt(mu)), as few as keep the time step at the lowest point
    # of the two-body arc within step_s
    from homa_jax.dynamics.kepler import arc_universal_anomaly

    r1, r2, tof = transfers(3, seed=4, tof=np.array([2500.0, 9000.0, 19000.0]))
    tight = dict(tol_km=1e-9)  # each lane at the root of its own discretisation, not just within 1 mm of it
    # long steps, so that two discretisations of an arc differ far above the 1e-12 compared below
    v1, _, status = (np.asarray(a) for a in hj.lambert_perturbed(r1, r2, tof, MODEL, step_s=300.0, **tight))
    assert np.all(status == hj.Status.OK)
    guess = np.asarray(hj.lambert(r1, r2, tof, MU)[0])
    span = np.asarray(arc_universal_anomaly(np.concatenate([r1, guess], 1), tof, MU))
    steps = np.ceil(span * lowest_radius(r1, guess, tof) / np.sqrt(MU) / 300.0).astype(int)
    assert list(steps) == [5, 13, 25] and np.all(steps < np.ceil(tof / 300.0))  # fewer than equal time steps
    for k, n in enumerate(steps):
        alone = np.asarray(hj.lambert_perturbed(r1[k], r2[k], tof[k], MODEL, steps=int(n), **tight)[0])
        np.testing.assert_allclose(v1[k], alone, rtol=0, atol=1e-12)
    # the short arc in the long one's steps is another discretisation (a lane's steps are its own)
    fine = np.asarray(hj.lambert_perturbed(r1[0], r2[0], tof[0], MODEL, steps=int(steps[-1]), **tight)[0])
    assert np.linalg.norm(fine - v1[0]) > 1e-10


def test_reverse_mode_through_a_flight_in_a_full_field_stores_steps_not_stages():
    # the optimiser's flights beyond zonal gravity recompute each step's stages in reverse mode: the
    # compiled gradient's temporaries stay small (storing the stages of 100 steps here takes 5.6 MB), and the
    # gradient is still that of the flight (central differences)
    from homa_jax.dynamics.flight import fly

    model = hj.ForceModel(gravity=(8, 8), third_bodies=("sun", "moon"), epoch="2024-03-01T00:00:00Z",
                          table_span_days=(-0.1, 1.1))
    x0 = np.asarray(hj.coe_to_rv(np.array([7000.0, 0.01, 0.9, 0.3, 0.2, 0.1]), MU))
    position_sum = lambda x: jnp.sum(fly(model, x, 0.0, 3000.0, 100)[0][:3])
    end, gradient = jax.jit(position_sum), jax.jit(jax.grad(position_sum))
    assert gradient.lower(x0).compile().memory_analysis().temp_size_in_bytes < 1_000_000
    h = np.array([1e-3] * 3 + [1e-6] * 3)  # km, km/s
    fd = [(float(end(x0 + e)) - float(end(x0 - e))) / (2 * e[k]) for k, e in enumerate(np.diag(h))]
    np.testing.assert_allclose(np.asarray(gradient(x0)), fd, rtol=1e-6)


def test_arcs_flown_in_one_scan_are_the_arcs_flown_one_by_one():
    # the optimiser's flights between burns share one scan; each arc must still be the flight `fly` makes
    # from the state after its burn, and so must the gradients with respect to the burns
    from homa_jax.dynamics.flight import fly, fly_arcs

    model = hj.ForceModel(gravity="J2")
    x0 = jnp.asarray(hj.coe_to_rv(np.array([7000.0, 0.01, 0.9, 0.3, 0.2, 0.1]), MU))
    times, steps = jnp.array([100.0, 1900.0, 2500.0, 6100.0]), (40, 20, 30)
    burn = lambda k, y, scale: scale * jnp.array([0.1, -0.05, 0.02])[k] * y[3:] / jnp.linalg.norm(y[3:])

    def one_by_one(scale):
        y, before, lows = x0, [], []
        for k, n in enumerate(steps):
            before.append(y)
            y, low = fly(model, y.at[3:].add(burn(k, y, scale)), times[k], times[k + 1] - times[k], n)
            lows.append(low)
        return jnp.stack(before), jnp.stack(lows), y

    def in_one_scan(scale):
        before, _, lows, y = fly_arcs(model, x0, times, steps, lambda k, y: burn(k, y, scale))
        return before, lows, y

    def flown(f):  # the flights' outputs, and the gradient of the final position's sum by the burns' scale
        def final(scale):
            out = f(scale)
            return jnp.sum(out[2][:3]), out
        return jax.jit(jax.value_and_grad(final, has_aux=True))(1.0)

    ((_, expected), expected_grad), ((_, got), got_grad) = flown(one_by_one), flown(in_one_scan)
    for a, b in zip(expected, got):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-13, atol=1e-10)
    np.testing.assert_allclose(float(got_grad), float(expected_grad), rtol=1e-11)
