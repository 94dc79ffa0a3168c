import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import homa_jax as hj
from conftest import ONE_MM_S
from homa_jax.lambert import lambert_izzo
from homa_jax.lambert.fastmath import acos_acosh, horner
from homa_jax.lambert.blocking import BLOCKING, Blocking
from homa_jax.lambert.roots import root
from homa_jax.lambert.tof import Q_POLY, SERIES_S1, minimum_time_of_flight, time_of_flight

MU = 398600.4418
# pykep 3.0.1 solutions (tests/data/README.md): 10,000 random geometries, then 5,000 with transfer angles
# within 3 degrees of 0 or 360 (lambda near +-1), where the paper's long-transfer guess used to fail
# the solver's pieces jitted as the solver uses them: one program per call shape, not one per eager operation
tof_jit = jax.jit(time_of_flight, static_argnums=2)
tmin_jit = jax.jit(minimum_time_of_flight, static_argnums=1)

DATA = [Path(__file__).parent / "data" / name for name in ("lambert_pykep.npz", "lambert_pykep_near_degenerate.npz")]
# lambda over [-1, 1], with steps down to 1e-12 from both ends (transfer angles near 360 and 0 degrees)
LAMBDA_GRID = np.concatenate([[-1.0], -1 + 10.0 ** -np.arange(1, 13), np.linspace(-0.99, 0.99, 199),
                              1 - 10.0 ** -np.arange(12, 0, -1), [1.0]])
DER_R1 = [22592.145603, -1599.915239, -19783.950506]
DER_R2 = [1922.067697, 4054.157051, -8925.727465]

# (name, mu, r1, r2, tof, kwargs, v1, v2 or None, tolerance km/s): Curtis's Example 5.2, Vallado's
# Example 5-7, Der's test cases I and II, GMAT's hyperbolic case, and the unit circle by hand
PUBLISHED = [
    ("curtis_ex5_2", 398600.0, [5000, 10000, 2100], [-14600, 2500, 7000], 3600.0, {},
     [-5.9925, 1.9254, 3.2456], [-3.3125, -4.1966, -0.38529], 1e-4),
    ("vallado_ex5_7", MU, [15945.34, 0, 0], [12214.83899, 10249.46731, 0], 76 * 60.0, {},
     [2.058913, 2.915965, 0], [-3.451565, 0.910315, 0], 1e-6),
    ("der_i_0rev_prograde", MU, [2249.171260, 1898.007100, 5639.599193], [1744.495443, -4601.556054, 4043.864391],
     1618.5, {}, [-2.09572809, 3.92602196, -4.94516810], [2.46309613, 0.84490197, 6.10890863], ONE_MM_S),
    ("der_ii_1rev_prograde_high", MU, DER_R1, DER_R2, 36000.0, dict(revs=1, branch="left"),
     [0.50335770, 0.61869408, -1.57176904], [-4.18334626, -1.13262727, 6.13307091], ONE_MM_S),
    ("der_ii_1rev_prograde_low", MU, DER_R1, DER_R2, 36000.0, dict(revs=1, branch="right"),
     [-2.45759553, 1.16945801, 0.43161258], [-5.53841370, 0.01822220, 5.49641054], ONE_MM_S),
    ("der_ii_1rev_retrograde_high", MU, DER_R1, DER_R2, 36000.0, dict(revs=1, branch="left", prograde=False),
     [1.33645655, -0.94654565, 0.30211211], None, ONE_MM_S),
    ("der_ii_1rev_retrograde_low", MU, DER_R1, DER_R2, 36000.0, dict(revs=1, branch="right", prograde=False),
     [-1.38861608, -0.47836611, 2.21280154], None, ONE_MM_S),
    # GMAT's hyperbolic case starts from v1 = (0, 10.35, 5.5) given to 3-4 figures
    ("gmat_hyperbolic", MU, [7100, 200, 1300], [-38113.5870, 67274.1946, 29309.5799], 12000.0, {},
     [0, 10.35, 5.5], [-3.6379, 4.4932, 1.7735], 5e-3),
    ("unit_circle_clockwise", 1.0, [1, 0, 0], [0, 1, 0], 1.5 * np.pi, dict(prograde=False),
     [0, -1, 0], [1, 0, 0], 1e-12),
]


@pytest.mark.parametrize("case", PUBLISHED, ids=[c[0] for c in PUBLISHED])
def test_published_lambert_vectors(case):
    _, mu, r1, r2, tof, kw, v1_ref, v2_ref, tol = case
    v1, v2 = hj.solve_lambert(np.array(r1, float), np.array(r2, float), tof, mu, **kw)
    np.testing.assert_allclose(v1, v1_ref, atol=tol)
    if v2_ref is not None:
        np.testing.assert_allclose(v2, v2_ref, atol=tol)


def test_der_ii_at_5_hours_has_no_1rev_solution():
    v1, v2, ok = hj.lambert_with_status(DER_R1, DER_R2, 5 * 3600.0, MU, revs=1)
    assert not bool(ok) and np.all(np.isnan(v1)) and np.all(np.isnan(v2))
    with pytest.raises(ValueError, match="no 1-revolution solution"):
        hj.solve_lambert(np.array(DER_R1), np.array(DER_R2), 5 * 3600.0, MU, revs=1)


@pytest.fixture(scope="module")
def pykep_reference():
    sets = [dict(np.load(path)) for path in DATA]
    assert len({float(d["mu"]) for d in sets}) == 1
    out = {k: (sets[0][k] if k == "mu" else np.concatenate([d[k] for d in sets])) for k in sets[0]}
    out["near_degenerate"] = np.arange(len(out["tof"])) >= len(sets[0]["tof"])
    return out


@pytest.mark.parametrize("prograde", [True, False])
def test_agrees_with_pykep_on_15000_geometries(pykep_reference, prograde):
    d = pykep_reference
    sel = d["cw"] != prograde
    v1, v2, ok, revs, right = hj.lambert_all(d["r1"][sel], d["r2"][sel], d["tof"][sel], float(d["mu"]),
                                          max_revs=2, prograde=prograde)
    v1, v2, ok = np.asarray(v1), np.asarray(v2), np.asarray(ok)
    ref1, ref2 = d["v1"][sel], d["v2"][sel]
    has = np.isfinite(ref1[..., 0])
    assert has[:, 1:].sum() > 1000  # the set really exercises multi-revolution branches
    assert not np.any(has & ~ok), "pykep found a solution that homa_jax did not"
    near = d["near_degenerate"][sel][:, None]
    for v, ref in ((v1, ref1), (v2, ref2)):
        rel = np.linalg.norm(v - ref, axis=-1) / np.linalg.norm(ref, axis=-1)
        assert np.max(rel[has & ~near]) < 1e-9
        # within a few thousandths of a degree of 0 or 360 degrees the problem is ill-conditioned and pykep
        # itself is off by up to 1.6e-9: on the worst such problem (a 359.9988-degree transfer) its v1
        # lands 1.8e-7 km from r2 and ours 9.5e-8 km. That all of ours land on r2 is checked below
        assert np.max(rel[has & near]) < 1e-8
    # the near-degenerate solutions, and any found beyond pykep's, must land on r2
    extra = ok & (~has | near)
    if extra.any():
        i, k = np.nonzero(extra)
        r = jax.jit(hj.kepler)(np.concatenate([d["r1"][sel][i], v1[i, k]], -1), d["tof"][sel][i], float(d["mu"]))
        r2 = d["r2"][sel][i]
        assert np.all(np.linalg.norm(np.asarray(r)[:, :3] - r2, axis=-1) <= 1e-9 * np.linalg.norm(r2, axis=-1))


def test_kepler_round_trip_lands_on_r2(pykep_reference):
    # 7,500 lanes: the padded batch (8,192) of the pykep comparisons above, whose compiled program this reuses
    r1, r2, tof = (pykep_reference[k][:7500] for k in ("r1", "r2", "tof"))
    v1, _, ok, revs, _ = hj.lambert_all(r1, r2, tof, MU, max_revs=2)
    lane, option = np.nonzero(np.asarray(ok))  # every solution of every option, propagated in one batch
    assert set(option) == set(range(len(revs)))
    x = jax.jit(hj.kepler)(np.concatenate([r1[lane], np.asarray(v1)[lane, option]], -1), tof[lane], MU)
    missed = np.linalg.norm(np.asarray(x)[:, :3] - r2[lane], axis=-1) > 1e-9 * np.linalg.norm(r2[lane], axis=-1)
    assert not missed.any(), f"options {np.unique(option[missed])} miss r2"


# (revs, branch, prograde) of each lane: the zero-revolution solver, and the multi-revolution one
GRADIENT_GROUPS = {"zero": [(0, "left", True), (0, "left", False)],
                   "multi": [(1, "left", True), (1, "right", True), (2, "right", False)]}


@pytest.mark.parametrize("group", GRADIENT_GROUPS)
def test_gradients_against_central_differences(group):
    # every option of a group in one program (options per lane, as the rendezvous solves its final arcs)
    cases = GRADIENT_GROUPS[group]
    r1, r2 = np.array([7000.0, 1000.0, -500.0]), np.array([-20000.0, 30000.0, 4000.0])
    revs = np.array([c[0] for c in cases], float)
    right, prograde = np.array([c[1] == "right" for c in cases]), np.array([c[2] for c in cases])
    tofs = 86400.0 * (0.6 + revs)  # solvable for each revs

    def v(r1_, r2_, t_, m, rb, pro):
        v1, v2, _ = lambert_izzo(r1_, r2_, t_, MU, m if group == "multi" else 0, pro, rb)
        return jnp.concatenate([v1, v2])

    # central differences: every component of r1 and r2 moved by 10 m and tof by 0.1 s, both signs
    steps = [(0, j, 1e-2) for j in range(3)] + [(1, j, 1e-2) for j in range(3)] + [(2, None, 1e-1)]

    def shifted(tof):
        out = []
        for sign in (1.0, -1.0):
            for k, j, h in steps:
                a = [np.copy(r1), np.copy(r2), np.array(tof)]
                if j is None:
                    a[k] = a[k] + sign * h
                else:
                    a[k][j] += sign * h
                out.append(a)
        return [np.stack([a[k] for a in out]) for k in range(3)]
    stacks = [np.stack(s) for s in zip(*(shifted(t) for t in tofs))]  # (cases, 14, ...)

    @jax.jit  # one program for the values, both modes and the differences of every case
    def derivatives(t, m, rb, pro, stacks_):
        def case(t_, m_, rb_, pro_, stack):
            f = lambda a, b, c: v(a, b, c, m_, rb_, pro_)
            return (f(r1, r2, t_), jax.jacfwd(f, argnums=(0, 1, 2))(r1, r2, t_),
                    jax.jacrev(f, argnums=(0, 1, 2))(r1, r2, t_), jax.vmap(f)(*stack))
        return jax.vmap(case)(t, m, rb, pro, stacks_)

    out = jax.tree_util.tree_map(np.asarray, derivatives(tofs, revs, right, prograde, stacks))
    for c in range(len(cases)):
        value, fwd, rev, f = jax.tree_util.tree_map(lambda a: a[c], out)
        assert np.all(np.isfinite(value)), cases[c]
        for J, R in zip(fwd, rev):
            np.testing.assert_allclose(J, R, rtol=1e-10, atol=1e-14)
        f = f.reshape(2, len(steps), -1)
        fd = np.stack([(f[0, m] - f[1, m]) / (2 * h) for m, (_, _, h) in enumerate(steps)], -1)
        for ad, cols in zip(fwd, (fd[:, 0:3], fd[:, 3:6], fd[:, 6])):
            np.testing.assert_allclose(ad, cols, rtol=1e-6, atol=1e-6 * np.abs(ad).max())
        # the same lane alone through the public solver: the same velocities
        alone = hj.lambert(r1, r2, tofs[c], MU, revs=int(revs[c]), branch=cases[c][1], prograde=bool(prograde[c]))
        np.testing.assert_allclose(value, np.concatenate(alone), rtol=1e-13)


def test_psi_is_arccos_and_arccosh_to_the_last_bits():
    # the solver's own arccos / arccosh (one polynomial for both) against NumPy's, over the whole range
    # the time-of-flight formula meets, including the ends z -> -1, z -> 1 and z >> 1
    rng = np.random.default_rng(3)
    ell_z = np.concatenate([rng.uniform(-1, 1, 20000), 1 - 10 ** rng.uniform(-12, 0, 5000),
                            -1 + 10 ** rng.uniform(-12, 0, 5000), [-1.0]])
    hyp_z = np.concatenate([1 + 10 ** rng.uniform(-12, 0, 10000), 10 ** rng.uniform(0, 8, 10000)])
    for z, ell, ref in ((ell_z, True, np.arccos(ell_z)), (hyp_z, False, np.arccosh(hyp_z))):
        w = np.sqrt(np.abs((1 - z) * (1 + z)))
        got = np.asarray(jax.jit(acos_acosh)(jnp.asarray(z), jnp.asarray(w), ell))
        assert np.max(np.abs(got - ref) / ref) < 1e-15
    # the ends exactly: arccos(1) = 0, arccos(-1) = pi (it once returned 0 there), arccosh(1) = 0
    ends = np.asarray(jax.jit(acos_acosh)(jnp.array([1.0, -1.0, 1.0]), jnp.zeros(3), jnp.array([True, True, False])))
    np.testing.assert_array_equal(ends, [0.0, np.pi, 0.0])


def test_zero_revolution_root_is_found_everywhere():
    # every (lambda, T) has one zero-revolution root; over lambda in [-1, 1], with steps down to 1e-12
    # from both ends, and T over six decades, the solver must find it, with T(x) = T to 1e-9. The paper's
    # long-transfer guess failed near lambda = 1 (transfer angles of a degree or less with long times),
    # and near lambda = -1 arccos(-1) came out 0, so that wrong roots were flagged converged
    lam, T = (jnp.asarray(a.ravel()) for a in np.meshgrid(LAMBDA_GRID, np.logspace(-3, 3, 121)))
    x, converged = jax.jit(lambda a, b: root(a, b, jnp.ones(a.shape, bool), True, 0))(lam, T)
    assert bool(jnp.all(converged))
    residual = jnp.abs(tof_jit(x, lam, 0) / T - 1)
    assert float(jnp.max(residual)) < 1e-9


@pytest.mark.parametrize("revs", [1, 2, 3])
def test_multirev_roots_near_the_minimum_time_are_found(revs):
    # just above T_min the two roots straddle x_min and the paper's guesses could start on the wrong side
    # (0.1% of such lanes, left branch, failed): over the lambda grid and T from 1e-6 to 1 above T_min,
    # where T < T(0) (T_min is computed there) both roots must be found, one on each side of x_min
    @jax.jit
    def roots(lam, T):
        x_min, t_min = minimum_time_of_flight(lam, revs)
        T = t_min * T
        known = T < time_of_flight(jnp.zeros_like(lam), lam, revs)
        return known, x_min, T, [root(lam, T, jnp.ones(lam.shape, bool), right, revs) for right in (False, True)]

    lam, factor = (jnp.asarray(a.ravel()) for a in np.meshgrid(LAMBDA_GRID[1:-1], 1 + np.logspace(-6, 0, 61)))
    known, x_min, T, ((x_left, ok_left), (x_right, ok_right)) = roots(lam, factor)
    assert int(known.sum()) > 5000
    for x, ok in ((x_left, ok_left), (x_right, ok_right)):
        assert bool(jnp.all(ok | ~known))
        assert float(jnp.max(jnp.where(known, jnp.abs(tof_jit(x, lam, revs) / T - 1), 0.0))) < 1e-9
    assert bool(jnp.all(jnp.where(known, (x_left < x_min) & (x_min < x_right), True)))


@pytest.mark.parametrize("revs", [1, 2])
def test_multirev_roots_next_to_the_kink_at_lambda_one_are_on_their_own_branch(revs):
    # |lambda| within 1e-5 of 1 (r1 and r2 metres apart), T just above T(0): y = sqrt(1 - lambda^2 (1 - x^2))
    # has a near-kink at x = 0, and Householder's steps crossed it. For 1 revolution 0.5 % of such lanes
    # found no left-branch root and 30 % found the right branch's instead (the same solution twice). Every
    # lane must find its root, on its own side of x_min, with T(x) = T to 1e-9
    d = np.geomspace(1e-14, 1e-5, 40)
    lam, factor = (a.ravel() for a in np.meshgrid(np.concatenate([1 - d, d - 1]), 1 + np.geomspace(1e-9, 0.2, 40)))

    @jax.jit
    def roots(lam, factor):
        T = time_of_flight(jnp.zeros_like(lam), lam, revs) * factor
        x_min = minimum_time_of_flight(lam, revs)[0]
        return T, x_min, [root(lam, T, jnp.ones(lam.shape, bool), right, revs) for right in (False, True)]

    lam = jnp.asarray(lam)
    T, x_min, ((x_left, ok_left), (x_right, ok_right)) = roots(lam, jnp.asarray(factor))
    for x, ok in ((x_left, ok_left), (x_right, ok_right)):
        assert bool(jnp.all(ok))
        assert float(jnp.max(jnp.abs(tof_jit(x, lam, revs) / T - 1))) < 1e-9
    assert bool(jnp.all((x_left <= x_min) & (x_min <= x_right)))


def test_battin_polynomial_is_the_hypergeometric_series():
    # the fitted polynomial for 2F1(3, 1; 5/2; S1) against the series itself, summed term by term to 60
    # terms in Python floats (|S1| <= 0.1: the terms fall below 1e-60)
    s1 = np.linspace(-SERIES_S1, SERIES_S1, 2001)
    ref = []
    for s in s1:
        term, terms = 1.0, []
        for k in range(60):
            terms.append(term)
            term *= (3.0 + k) / (2.5 + k) * s
        ref.append(math.fsum(terms))
    got = np.asarray(horner(Q_POLY, jnp.asarray(s1)))
    assert np.max(np.abs(got / np.array(ref) - 1)) < 4e-16


@pytest.mark.parametrize("revs", [1, 2, 3])
def test_minimum_time_of_flight_is_the_minimum(revs):
    # against a brute-force minimum over a grid of x, for lambda over (-1, 1) and densely near -1, where
    # Halley's first step from x = 0 used to overshoot to the edge (and the solver then saw no solution)
    lam = np.concatenate([np.linspace(-0.9999, 0.9999, 120), np.linspace(-0.9999, -0.98, 80)])
    x_grid = np.linspace(-0.999, 0.999, 4001)
    t_grid = np.asarray(tof_jit(jnp.asarray(x_grid)[None, :], jnp.asarray(lam)[:, None], revs)).min(axis=1)
    _, t_min = tmin_jit(jnp.asarray(lam), revs)
    t_min = np.asarray(t_min)
    assert np.all(t_min <= t_grid * (1 + 1e-13))  # at least as low as every grid point
    assert np.all(t_min >= t_grid * (1 - 1e-6))  # and the grid (spacing 5e-4) comes within 1e-6 of it


def test_multirev_with_lambda_near_minus_one_is_solved():
    # r2 1.15 degrees behind r1: a 358.85-degree prograde transfer, lambda = -0.990. pykep finds both
    # 1-revolution solutions at 1.02 T_min; both must exist here and land on r2
    mu, r = 398600.4418, 7000.0
    d = np.radians(-1.15)
    r1, r2 = np.array([r, 0.0, 0.0]), r * np.array([np.cos(d), np.sin(d), 0.0])
    c = np.linalg.norm(r2 - r1)
    s = (2 * r + c) / 2
    lam = -np.sqrt(1 - c / s)
    assert -0.991 < lam < -0.989
    tof = 1.02 * float(tmin_jit(jnp.asarray(lam), 1)[1]) / np.sqrt(2 * mu / s**3)
    for branch in ("left", "right"):
        v1, _, ok = hj.lambert_with_status(r1, r2, tof, mu, revs=1, branch=branch)
        assert bool(ok), branch
        landed = np.asarray(hj.kepler(np.concatenate([r1, np.asarray(v1)]), tof, mu))[:3]
        assert np.linalg.norm(landed - r2) < 1e-9 * r


def test_per_lane_direction_and_branch_match_separate_calls():
    # prograde and right_branch as arrays (one per lane), as the rendezvous solves its final-arc options
    solve = jax.jit(lambert_izzo, static_argnums=4)
    r1, r2 = np.array([22592.145603, -1599.915239, -19783.950506]), np.array([1922.067697, 4054.157051, -8925.727465])
    lanes = [(right, pro) for right in (False, True) for pro in (True, False)]
    right, prograde = (jnp.array([lane[i] for lane in lanes]) for i in (0, 1))
    v1, v2, ok = solve(jnp.broadcast_to(r1, (4, 3)), r2, 36000.0, 398600.4418, 1, prograde, right)
    for k, (rb, pro) in enumerate(lanes):
        w1, w2, w_ok = solve(r1, r2, 36000.0, 398600.4418, 1, pro, rb)
        assert bool(ok[k]) and bool(w_ok)
        np.testing.assert_allclose(v1[k], w1, rtol=1e-14)
        np.testing.assert_allclose(v2[k], w2, rtol=1e-14)


def _near_parabolic_tof(r1, r2, mu, factor):
    """tof that puts the 0-revolution solution at factor x the parabolic time (x near 1: Battin's series)."""
    r1n, r2n, c = np.linalg.norm(r1, axis=-1), np.linalg.norm(r2, axis=-1), np.linalg.norm(r2 - r1, axis=-1)
    s = 0.5 * (r1n + r2n + c)
    lam = np.sqrt(1 - c / s) * np.sign(np.cross(r1, r2)[..., 2])
    return factor * 2.0 / 3.0 * (1 - lam**3) / np.sqrt(2 * mu / s**3)


@pytest.mark.parametrize("revs, branch", [(0, "left"), (2, "left")])
def test_gradients_on_many_geometries_including_mu(revs, branch):
    # 24 random geometries each, prograde: transfer angles above and below 180 degrees (lambda of both
    # signs), and for 0 revs hyperbolic, near-parabolic (Battin's series) and elliptic times of flight
    rng = np.random.default_rng(7 + revs)
    n = 24
    d = rng.normal(size=(2, n, 3))
    r1 = d[0] / np.linalg.norm(d[0], axis=-1, keepdims=True) * rng.uniform(6600, 45000, (n, 1))
    r2 = d[1] / np.linalg.norm(d[1], axis=-1, keepdims=True) * rng.uniform(6600, 45000, (n, 1))
    if revs == 0:
        tof = _near_parabolic_tof(r1, r2, MU, np.repeat([0.5, 0.99, 1.01, 3.0], n // 4))
    else:
        tof = 86400.0 * (0.6 + revs) * rng.uniform(1.0, 2.0, n)
    args = (r1, r2, tof, MU * np.ones(n))
    assert len(np.unique(np.sign(np.cross(r1, r2)[:, 2]))) == 2

    def v(a, b, t, m):
        return jnp.concatenate(hj.lambert(a, b, t, m, revs=revs, branch=branch))

    # central differences: 3 + 3 + 1 + 1 perturbed copies of every argument, both signs, in one batch
    steps = [(0, j, 1e-2) for j in range(3)] + [(1, j, 1e-2) for j in range(3)] + [(2, None, 1e-6), (3, None, 1e-6)]
    shifted = []
    for sgn in (1.0, -1.0):
        for k, j, h in steps:
            a = [np.copy(x) for x in args]
            if j is None:
                a[k] = a[k] * (1 + sgn * h)
            else:
                a[k][:, j] += sgn * h
            shifted.append(a)
    stacks = [np.concatenate([a[k] for a in shifted]) for k in range(4)]

    @jax.jit  # one program for the values, both modes and the differences
    def derivatives(args_, stacks_):
        return (jax.vmap(v)(*args_), jax.vmap(jax.jacfwd(v, argnums=(0, 1, 2, 3)))(*args_),
                jax.vmap(jax.jacrev(v, argnums=(0, 1, 2, 3)))(*args_), jax.vmap(v)(*stacks_))

    value, jf, jr, f = derivatives(args, stacks)
    keep = np.all(np.isfinite(np.asarray(value)), axis=-1)
    assert keep.sum() >= n // 2
    f = np.asarray(f).reshape(2, len(steps), n, -1)
    for k in range(4):
        fwd, rev = np.asarray(jf[k]), np.asarray(jr[k])
        np.testing.assert_allclose(fwd[keep], rev[keep], rtol=1e-9, atol=1e-12 * np.abs(fwd[keep]).max())
        cols = [(f[0, m] - f[1, m]) / (2 * (h if j is not None else h * args[k][:, None]))
                for m, (kk, j, h) in enumerate(steps) if kk == k]
        fd = np.stack(cols, -1) if k < 2 else cols[0]
        fwd, fd = fwd[keep].reshape(keep.sum(), -1), fd[keep].reshape(keep.sum(), -1)
        err = np.abs(fwd - fd).max(axis=1) / np.abs(fwd).max(axis=1)
        assert np.all(err <= 1e-6), (k, err)


def test_degenerate_and_impossible_inputs():
    r1 = np.array([7000.0, 0, 0])
    _, _, ok = hj.lambert_with_status(r1, -2 * r1, 5000.0, MU)  # 180 degrees: plane undefined
    assert not bool(ok)
    _, _, ok = hj.lambert_with_status(r1, 2 * r1, 5000.0, MU)  # 0 degrees
    assert not bool(ok)
    _, _, ok = hj.lambert_with_status(r1, [0.0, 8000.0, 0.0], -5.0, MU)
    assert not bool(ok)
    _, _, ok = hj.lambert_with_status([0.0, 0, 0], [0.0, 8000.0, 0.0], 100.0, MU)
    assert not bool(ok)
    with pytest.raises(ValueError, match="180 degrees"):
        hj.solve_lambert(r1, -2 * r1, 5000.0, MU)
    with pytest.raises(ValueError, match="tof must be positive"):
        hj.solve_lambert(r1, np.array([0.0, 8000.0, 0.0]), 0.0, MU)
    with pytest.raises(ValueError, match="non-zero"):
        hj.solve_lambert(np.zeros(3), np.array([0.0, 8000.0, 0.0]), 10.0, MU)
    with pytest.raises(ValueError, match="revs"):
        hj.lambert(r1, np.array([0.0, 8000.0, 0.0]), 10.0, MU, revs=-1)
    with pytest.raises(ValueError, match="branch"):
        hj.lambert(r1, np.array([0.0, 8000.0, 0.0]), 10.0, MU, revs=1, branch="middle")
    with pytest.raises(ValueError, match=r"r1 must have shape \(..., 3\), got shape \(2,\)"):
        hj.lambert(np.array([7000.0, 0.0]), np.array([0.0, 8000.0]), 3000.0, MU)
    with pytest.raises(ValueError, match="mu must be positive"):
        hj.lambert(r1, np.array([0.0, 8000.0, 0.0]), 3000.0, -MU)
    with pytest.raises(ValueError, match=r"r2 must have shape \(..., 3\), got shape \(2,\)"):
        hj.lambert_all(r1, np.array([0.0, 8000.0]), 3000.0, MU)
    with pytest.raises(ValueError, match="mu must be positive"):
        hj.lambert_all(r1, np.array([0.0, 8000.0, 0.0]), 3000.0, 0.0)
    with pytest.warns(RuntimeWarning, match="2 of 3 Lambert problems have no solution"):
        v1, _ = hj.lambert(np.stack([r1, r1, r1]), np.array([[0.0, 8000.0, 0.0], r1, [0.0, 8000.0, 0.0]]),
                           np.array([3000.0, 3000.0, -1.0]), MU)
    assert np.all(np.isfinite(v1[0])) and np.all(np.isnan(v1[1:]))


def test_strict_lambert_raises_from_python_and_reports_through_checkify_under_jit():
    from jax.experimental import checkify

    r1 = np.array([7000.0, 0, 0])
    r2 = np.array([[0.0, 8000.0, 0.0], [7000.0, 0, 0], [0.0, 8000.0, 0.0]])
    tof = np.array([3000.0, 3000.0, -1.0])
    with pytest.raises(ValueError, match=r"2 of 3 Lambert problems have no solution \(lanes 1, 2\)"):
        hj.lambert(r1, r2, tof, MU, strict=True)
    v1, _ = hj.lambert(r1, r2[0], 3000.0, MU, strict=True)  # solvable: the same answer as without strict
    np.testing.assert_array_equal(v1, hj.lambert(r1, r2[0], 3000.0, MU)[0])
    solve = jax.jit(checkify.checkify(lambda a, b, t: hj.lambert(a, b, t, MU, strict=True)[0]))
    err, v = solve(r1, r2, tof)
    assert "2 of 3 lanes failed (strict=True)" in str(err.get())
    assert np.all(np.isnan(np.asarray(v)[1:]))  # the per-lane values are still those of strict=False
    err, _ = solve(r1, r2[[0, 0, 0]], np.full(3, 3000.0))
    assert err.get() is None


def test_near_180_degrees_is_solved():
    # 1e-6 rad short of 180 deg: well defined (if ill-conditioned), and the arc reaches r2
    r1 = np.array([7000.0, 0.0, 0.0])
    ang = np.pi - 1e-6
    r2 = 42164.0 * np.array([np.cos(ang), np.sin(ang), 0.0])
    v1, _ = hj.solve_lambert(r1, r2, 19000.0, MU)
    x = hj.kepler(jnp.concatenate([r1, v1]), 19000.0, MU)
    np.testing.assert_allclose(x[:3], r2, atol=1e-6)


def test_vmap_shapes_and_broadcasting():
    r1 = np.broadcast_to([7000.0, 0.0, 0.0], (4, 5, 3))
    r2 = np.array([0.0, 9000.0, 1000.0])
    tof = np.linspace(1000.0, 9000.0, 5)
    v1, v2 = jax.jit(hj.lambert, static_argnums=3)(r1, r2, tof, MU)
    assert v1.shape == v2.shape == (4, 5, 3)
    v1b, _ = jax.jit(jax.vmap(lambda t: hj.lambert(r1[0, 0], r2, t, MU)))(tof)
    np.testing.assert_allclose(v1b, v1[0], rtol=1e-14)
    v1a, _, ok, revs, right = hj.lambert_all(r1, r2, tof, MU, max_revs=2)
    assert v1a.shape == (4, 5, 5, 3) and ok.shape == (4, 5, 5) and list(revs) == [0, 1, 1, 2, 2]


@pytest.mark.parametrize("revs", [0, 2])
def test_blocked_and_gathered_paths_give_the_plain_solution(pykep_reference, revs):
    # large batches are solved in blocks, and the last Householder steps run on the gathered lanes still
    # moving (or, when too many move, on the whole batch): every path must give the same solution
    d = pykep_reference
    # random transfers and near-degenerate ones: for 0 revolutions only the latter leave lanes moving
    # after the full steps (7 %), which the tail must then find
    n_random = 501
    lanes = np.r_[0:n_random, len(d["tof"]) - 500:len(d["tof"])]
    r1, r2, tof = d["r1"][lanes], d["r2"][lanes], d["tof"][lanes] * (1 + 3 * revs)

    def solve(blocking):
        return [np.asarray(a) for a in jax.jit(lambda a, b, t: lambert_izzo(a, b, t, MU, revs, True, False, blocking))(
            r1, r2, tof)]

    plain = solve(BLOCKING)
    assert plain[2].sum() > 500
    # parts of 500 and 501 lanes in blocks of 100 and 84 (a multiple of ALIGN, the last block padded);
    # then only 8 lanes gathered, fewer than move
    for blocking in (Blocking(block=100, tail=(1 / 8, 64)), Blocking(block=10**9, tail=(0.0, 8))):
        other = solve(blocking)
        np.testing.assert_array_equal(other[2], plain[2])
        for a, b in zip(other[:2], plain[:2]):  # the same to rounding (different fusions, different blocks)
            ok = plain[2]
            assert np.all(np.isnan(a[~ok])) and np.all(np.isnan(b[~ok]))
            rel = np.linalg.norm(a - b, axis=-1) / np.linalg.norm(b, axis=-1)
            # the near-degenerate transfers magnify rounding (1.1e-14 seen; pykep agrees to 1e-8 there)
            random = np.arange(len(ok)) < n_random
            assert np.max(rel[ok & random]) < 1e-14 and np.max(rel[ok & ~random]) < 1e-12


def test_derivatives_of_a_batch_solved_in_parts_are_those_of_the_plain_solution(pykep_reference):
    # above `block` lanes each part of the batch computes its own tangents (split with lax.split, whose
    # transpose is a concatenation), above `tangent_block` lanes in padded blocks under jax.checkpoint:
    # forward and reverse mode must give the plain batch's derivatives. The splitting does not depend on
    # revs (derivatives for revs >= 1: the tests above), so revs = 0 here
    d = pykep_reference
    n = 1001
    r1, r2, tof = d["r1"][:n], d["r2"][:n], d["tof"][:n]
    mu = MU * np.ones(n)  # per lane, so that its tangent is split with the rest
    tangents = tuple(np.random.default_rng(3).normal(size=np.shape(a)) for a in (r1, r2, tof, mu))

    def derivatives_now(blocking):
        def velocities(a, b, t, m):
            return lambert_izzo(a, b, t, m, 0, True, False, blocking)[:2]

        def cost(a, b, t, m):
            v1, v2 = velocities(a, b, t, m)
            ok = jnp.isfinite(v1[:, 0])
            return jnp.sum(jnp.where(ok, jnp.linalg.norm(jnp.where(ok[:, None], v1, 0.0), axis=-1)
                                     + jnp.linalg.norm(jnp.where(ok[:, None], v2, 0.0), axis=-1), 0.0))

        @jax.jit
        def derivatives(*args):  # one compilation for both modes
            value, grads = jax.value_and_grad(cost, argnums=(0, 1, 2, 3))(*args)
            return value, grads, jax.jvp(velocities, args, tangents)[1]

        value, grads, tangent = derivatives(r1, r2, tof, mu)
        return [np.asarray(value)] + [np.asarray(g) for g in grads] + [np.asarray(t) for t in tangent]

    plain = derivatives_now(BLOCKING)
    # parts of 500 and 501 lanes, each in blocks; tangents in 8 blocks of 64 per part, padded
    split = derivatives_now(Blocking(block=100, tangent_block=64))
    assert np.isfinite(plain[0]) and np.count_nonzero(plain[3]) > 500
    for a, b in zip(split, plain):
        finite = np.isfinite(b)
        np.testing.assert_array_equal(np.isfinite(a), finite)
        np.testing.assert_allclose(a[finite], b[finite], rtol=1e-12, atol=1e-12 * np.abs(b[finite]).max())


def test_float32_inputs_are_promoted():
    v1, _ = hj.lambert(np.array([7000.0, 0, 0], np.float32), np.array([0, 9000.0, 0], np.float32),
                       np.float32(3000.0), MU)
    assert v1.dtype == jnp.float64


def test_jitted_lambert_does_not_recompile(caplog):
    f = jax.jit(lambda a, b, t: hj.lambert(a, b, t, MU))
    f(np.array([7000.0, 0, 0]), np.array([0, 9000.0, 0]), 3000.0)
    with jax.log_compiles(True), caplog.at_level("WARNING"):
        f(np.array([7100.0, 0, 0]), np.array([0, 9100.0, 10.0]), 3100.0)
    assert not [r for r in caplog.records if "Compiling" in r.getMessage()]


def test_calls_from_python_compile_one_program_per_padded_batch_size(caplog):
    # 33..40 lanes share the program padded to 40; each lane's answer is the one it has in the largest call
    rng = np.random.default_rng(5)
    r1, r2 = rng.uniform(-9000, 9000, (2, 40, 3)) + [[[7000.0, 0, 0]], [[0, 8000.0, 0]]]
    tof = rng.uniform(2000.0, 6000.0, 40)
    sizes = (33, 36, 40)
    with jax.log_compiles(True), caplog.at_level("WARNING"):
        one = [hj.lambert_with_status(r1[:n], r2[:n], tof[:n], MU) for n in sizes]
        every = [hj.lambert_all(r1[:n], r2[:n], tof[:n], MU) for n in sizes]
    for name, out in (("_solve", one), ("_solve_all", every)):
        compiles = [r for r in caplog.records if f"Compiling jit({name})" in r.getMessage()]
        assert len(compiles) == 1, [r.getMessage()[:80] for r in compiles]
        for n, x in zip(sizes, out):
            assert x[0].shape[:1] == (n,)
            for a, b in zip(x[:3], out[-1][:3]):
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b)[:n])
    assert np.all(one[-1][2])


def test_every_multi_revolution_option_shares_one_program_and_matches_lambert_all(caplog):
    # revs, branch and direction are arguments of the compiled solver, not part of its key: twelve options
    # of a 40-lane batch compile at most the zero-revolution program and the multi-revolution one (fewer
    # where an earlier test compiled them for this padded size), where they once compiled twelve
    rng = np.random.default_rng(6)
    r1, r2 = rng.uniform(-9000, 9000, (2, 40, 3)) + [[[7000.0, 0, 0]], [[0, 30000.0, 0]]]
    tof = rng.uniform(1.5, 3.0, 40) * 86400.0
    options = [(m, branch, pro) for m in (0, 1, 2) for branch in ("left", "right") for pro in (True, False)]
    with jax.log_compiles(True), caplog.at_level("WARNING"):
        out = {o: hj.lambert_with_status(r1, r2, tof, MU, *o[:1], prograde=o[2], branch=o[1]) for o in options}
    compiles = [r for r in caplog.records if "Compiling jit(_solve)" in r.getMessage()]
    assert len(compiles) <= 2, [r.getMessage()[:80] for r in compiles]
    for pro in (True, False):
        v1, v2, ok, revs, right = hj.lambert_all(r1, r2, tof, MU, max_revs=2, prograde=pro)
        for k, (m, is_right) in enumerate(zip(revs, right)):
            a1, a2, a_ok = out[(m, "right" if is_right else "left", pro)]
            np.testing.assert_array_equal(np.asarray(a_ok), np.asarray(ok[:, k]))
            np.testing.assert_allclose(np.asarray(a1), np.asarray(v1[:, k]), rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(np.asarray(a2), np.asarray(v2[:, k]), rtol=1e-13, atol=1e-13)
        assert np.asarray(ok)[:, 1:].any()


def test_the_core_solver_takes_one_number_of_revolutions_per_lane():
    # one call of the multi-revolution solver with revs per lane: each lane's answer is the one it has alone,
    # and a lane whose revs is not a whole number >= 1 is not ok
    r1, r2 = np.array(DER_R1), np.array(DER_R2)
    revs = np.array([1.0, 2.0, 0.0, 1.5])
    v1, v2, ok = jax.jit(lambda m: lambert_izzo(np.tile(r1, (4, 1)), r2, 3 * 86400.0, MU, m))(revs)
    np.testing.assert_array_equal(np.asarray(ok), [True, True, False, False])
    for k in (0, 1):
        alone = hj.lambert(r1, r2, 3 * 86400.0, MU, revs=int(revs[k]))
        np.testing.assert_allclose(np.asarray(v1[k]), np.asarray(alone[0]), rtol=1e-13)
        np.testing.assert_allclose(np.asarray(v2[k]), np.asarray(alone[1]), rtol=1e-13)
    assert np.all(np.isnan(np.asarray(v1[2:])))


def test_calls_from_python_are_compiled_with_split_heaps_and_calls_under_a_trace_join_the_callers_program(monkeypatch):
    from homa_jax import compiled
    from homa_jax.lambert import api

    compiled.clear()
    jit, compilations = jax.jit, []
    monkeypatch.setattr(jax, "jit", lambda *a, **k: compilations.append(k.get("compiler_options")) or jit(*a, **k))
    r1, r2, tof = np.array(DER_R1), np.array(DER_R2), 36000.0
    direct = hj.lambert(r1, r2, tof, MU, revs=1)
    traced = jit(lambda a, b, t: hj.lambert(a, b, t, MU, revs=1))(r1, r2, tof)
    # no tracer among the arguments, but under the caller's jit: a jit with compiler options would raise there
    constants = jit(lambda: hj.lambert(r1, r2, tof, MU, revs=1))()
    # only the call from Python compiles a program of its own
    assert compilations == [api.COMPILER_OPTIONS if jax.default_backend() == "cpu" else None]
    for a, b, c in zip(direct, traced, constants):
        np.testing.assert_array_equal(a, b)  # the option changes where temporaries live, not the arithmetic
        np.testing.assert_allclose(c, a, rtol=1e-14)  # XLA folds the constants, rounding differently
    np.testing.assert_allclose(direct[0], PUBLISHED[3][6], atol=ONE_MM_S)
