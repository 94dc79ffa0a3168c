import jax
import jax.numpy as jnp
import numpy as np
import pytest

import homa_jax as hj
from conftest import ONE_MM

MU = hj.EARTH.mu
deg = np.radians
X0 = np.asarray(hj.coe_to_rv(np.array([14000.0, 0.5, deg(60), deg(80), deg(10), deg(170)]), MU))


def test_two_body_propagation_matches_kepler():
    ts = np.linspace(0, 2 * 16486.0, 9)
    traj = hj.propagate(X0, ts)
    ref = hj.kepler(X0, ts, MU)
    assert traj.shape == (9, 6)
    assert float(jnp.max(jnp.linalg.norm(traj[:, :3] - ref[:, :3], axis=-1))) < 10 * ONE_MM


def test_state_transition_matrix_by_forward_mode_is_keplers():
    # derivatives="forward": jax.jacfwd through the adaptive integration (6 tangents, one pass), against the
    # exact STM of the analytic solution
    fwd = np.asarray(jax.jit(jax.jacfwd(lambda y: hj.propagate(y, [3000.0], derivatives="forward")[-1]))(X0))
    exact = np.asarray(jax.jit(jax.jacfwd(lambda y: hj.kepler(y, 3000.0, MU)))(X0))
    np.testing.assert_allclose(fwd, exact, rtol=0, atol=1e-11 * np.abs(exact).max())
    with pytest.raises(ValueError, match="derivatives must be one of"):
        hj.propagate(X0, [3000.0], derivatives="backward")


def test_backward_propagation():
    ts = -np.linspace(0, 5000.0, 3)
    traj = hj.propagate(X0, ts)
    np.testing.assert_allclose(traj[-1], hj.kepler(X0, ts[-1], MU), atol=1e-8)


@pytest.mark.parametrize("solver", ["ode45", "ode23", "ode113", "tsit5", "ode15s", "ode23s", "ode23t"])
def test_solver_catalogue_reaches_kepler(solver):
    ts = np.array([0.0, 3000.0])
    traj = hj.propagate(X0, ts, solver=solver, rtol=1e-9, atol=1e-9)
    err = float(jnp.linalg.norm(traj[-1, :3] - hj.kepler(X0, 3000.0, MU)[:3]))
    assert err < 1e-4  # 10 cm at rtol 1e-9 over 3000 s (the methods give 0.1 mm to 1 cm)


@pytest.mark.parametrize("solver, step_s, low, high", [
    ("ode45", 60.0, 4.3, 5.7),    # Dormand-Prince 5(4)
    ("tsit5", 60.0, 4.3, 5.7),    # Tsitouras 5(4)
    ("ode23", 20.0, 2.7, 3.3),    # Bogacki-Shampine 3(2)
    ("ode113", 250.0, 7.0, 11.0),  # Dormand-Prince 8(5,3): before double precision's floor, above 8
    ("heun", 20.0, 1.7, 2.3),     # a second-order method, which no MATLAB name may map to
])
def test_fixed_step_order_of_convergence_is_the_methods(solver, step_s, low, high):
    """The order p from the errors at steps h and h/2 on a Kepler orbit, in one call: the second lane is the
    first orbit scaled by 2^(2/3) in length and 2 in time, so that the step h is h/2 of its own time scale."""
    x_a = np.asarray(hj.coe_to_rv(np.array([7000.0, 0.05, 0.9, 0.3, 0.5, 0.2]), MU))
    scale = 2.0 ** (2.0 / 3.0)
    x_b = np.concatenate([scale * x_a[:3], scale / 2.0 * x_a[3:]])
    span = step_s * round(6000.0 / step_s)
    traj = np.asarray(hj.propagate(np.stack([x_a, x_b]), np.array([0.0, span, 2 * span]), solver=solver,
                                   step_s=step_s))
    err_h = np.linalg.norm(traj[0, 1, :3] - np.asarray(hj.kepler(x_a, span, MU))[:3])
    err_h2 = np.linalg.norm(traj[1, 2, :3] - np.asarray(hj.kepler(x_b, 2 * span, MU))[:3]) / scale
    assert low < np.log2(err_h / err_h2) < high


def test_matlab_names_give_the_documented_diffrax_solvers():
    import diffrax
    from homa_jax.dynamics.solvers import get_solver

    expected = {"ode45": diffrax.Dopri5, "ode23": diffrax.Bosh3, "ode113": diffrax.Dopri8,
                "ode15s": diffrax.Kvaerno5, "ode23s": diffrax.Kvaerno3, "ode23t": diffrax.Kvaerno3}
    for name, cls in expected.items():
        assert type(get_solver(name)) is cls, name


def test_unknown_solver_lists_valid_names():
    with pytest.raises(ValueError, match="ode45.*"):
        hj.propagate(X0, [0.0, 10.0], solver="rk4000")


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="shape"):
        hj.propagate(X0[:5], [0.0, 1.0])
    with pytest.raises(ValueError, match="NaN"):
        hj.propagate(X0 * np.nan, [0.0, 1.0])
    with pytest.raises(ValueError, match="monotonic"):
        hj.propagate(X0, [0.0, 10.0, 5.0])
    with pytest.raises(ValueError, match="monotonic"):
        hj.propagate(X0, [-10.0, 10.0])


def test_batched_propagation_shapes():
    xs = np.stack([X0, X0 * 1.01, X0 * 0.99]).reshape(3, 1, 6)
    traj = hj.propagate(xs, np.linspace(0, 100.0, 4))
    assert traj.shape == (3, 1, 4, 6)


def test_j2_nodal_regression_matches_secular_theory():
    # secular rate of the node: dRAAN/dt = -3/2 n J2 (R/p)^2 cos i (Vallado eq. 9-41)
    a, e, i = 7000.0, 0.01, deg(50)
    x0 = hj.coe_to_rv(np.array([a, e, i, deg(30), deg(40), 0.0]), MU)
    T = float(hj.period(a, MU))
    n_orbits = 10
    model = hj.ForceModel(gravity="J2")
    traj = hj.propagate(x0, np.array([0.0, n_orbits * T]), model, rtol=1e-11, atol=1e-11)
    raan = np.asarray(hj.rv_to_coe(traj, MU))[:, 3]
    j2, R = hj.EARTH.zonal[0], hj.EARTH.gravity_radius
    rate = -1.5 * np.sqrt(MU / a**3) * j2 * (R / (a * (1 - e * e))) ** 2 * np.cos(i)
    # osculating vs mean elements differ by short-period terms of order J2 (~1e-3 of the drift here)
    np.testing.assert_allclose(raan[-1] - raan[0], rate * n_orbits * T, rtol=2e-2)


def test_zonal_acceleration_is_gradient_of_potential():
    from homa_jax.dynamics.forces import zonal_acceleration, zonal_potential
    r = np.array([5000.0, 3000.0, 4000.0])
    z = hj.EARTH.zonal
    acc = np.asarray(zonal_acceleration(np.concatenate([r, np.zeros(3)]), MU, hj.EARTH.radius, z))
    fd = np.zeros(3)
    for j in range(3):
        e = np.zeros(3)
        e[j] = 1e-3
        fd[j] = (zonal_potential(r + e, MU, hj.EARTH.radius, z) - zonal_potential(r - e, MU, hj.EARTH.radius, z)) / 2e-3
    np.testing.assert_allclose(acc, fd, rtol=1e-7)
    # J2 alone against the textbook closed form (Vallado eq. 8-30)
    j2, R = z[0], hj.EARTH.radius
    rn = np.linalg.norm(r)
    k = -1.5 * j2 * MU * R**2 / rn**5
    closed = k * np.array([r[0] * (1 - 5 * r[2] ** 2 / rn**2), r[1] * (1 - 5 * r[2] ** 2 / rn**2),
                           r[2] * (3 - 5 * r[2] ** 2 / rn**2)])
    acc_j2 = np.asarray(zonal_acceleration(np.concatenate([r, np.zeros(3)]), MU, R, z[:1]))
    np.testing.assert_allclose(acc_j2, closed, rtol=1e-12)


def test_user_term_composes():
    push = lambda t, y: jnp.broadcast_to(jnp.array([0.0, 0.0, 1e-6]), y[..., :3].shape)
    model = hj.ForceModel(extra=(push,))
    traj = hj.propagate(X0, np.array([0.0, 100.0]), model)
    ref = hj.kepler(X0, 100.0, MU)
    # a constant 1e-6 km/s^2 along z adds about a t^2 / 2 = 5 m
    assert abs(float(traj[-1, 2] - ref[2]) - 0.5e-6 * 100.0**2) < 1e-4


def test_force_model_refuses_what_it_does_not_have():
    with pytest.raises(ValueError, match="J2"):
        hj.ForceModel(gravity="J9")
    with pytest.raises(ValueError, match="zonal terms only up to"):
        hj.ForceModel(central="mars", gravity="J4")
    with pytest.raises(TypeError, match="drag must be a homa_jax.dynamics.Drag"):
        hj.ForceModel(drag={"cd": 2.2})
    with pytest.raises(ValueError, match="unknown body"):
        hj.ForceModel(central="pluto")


def test_any_body_can_be_central():
    x0 = hj.coe_to_rv(np.array([3000.0, 0.1, 0.3, 0.0, 0.0, 0.0]), hj.MOON.mu)
    model = hj.ForceModel(central=hj.MOON)
    traj = hj.propagate(x0, np.array([0.0, 3600.0]), model)
    np.testing.assert_allclose(traj[-1, :3], hj.kepler(x0, 3600.0, hj.MOON.mu)[:3], atol=1e-5)


def test_orekit_j2_only_table4_orbit_over_one_period():
    """Orekit 13's J2OnlyPerturbation (EGM96 J2 with its reference radius 6378.1363 km, pole along GCRF z;
    tests/data/README.md) on the HOMA paper's Table 4 orbit over one period (26,064 s): within 2 mm.
    With the WGS-84 radius 6378.137 km in place of the field's own this misses by 26 mm."""
    from pathlib import Path

    d = np.load(Path(__file__).parent / "data" / "orekit_j2_table4.npz")
    assert float(d["radius_km"]) == hj.EARTH.gravity_radius and float(d["j2"]) == hj.EARTH.zonal[0]
    model = hj.ForceModel(gravity="J2", epoch="2024-01-01T00:00:00Z")
    traj = np.asarray(hj.propagate(d["states"][0], d["t_s"][1:], model, rtol=1e-13, atol=1e-13))
    assert np.linalg.norm(traj[:, :3] - d["states"][1:, :3], axis=1).max() < 2 * ONE_MM


def test_harris_priester_density_goes_on_below_100_km():
    """Below the table's 100 km the density follows Vallado's exponential model (Table 8-4: 3.396e-6 kg/m^3
    at 90 km), met continuously at 100 km, and keeps rising towards the ground."""
    from homa_jax.dynamics.nongravitational import harris_priester_density

    r, sun = jnp.array([7000.0, 0.0, 0.0]), jnp.array([1.5e8, 0.0, 0.0])
    h = jnp.array([0.0, 50.0, 90.0, 100.0 - 1e-6, 100.0, 100.0 + 1e-6, 150.0])
    rho = np.asarray(harris_priester_density(h, r, sun))
    assert np.all(np.diff(rho) < 0) and rho[0] > 1.0
    assert rho[3] / rho[4] == pytest.approx(1.0, abs=1e-5) and rho[5] / rho[4] == pytest.approx(1.0, abs=1e-5)
    assert rho[2] == pytest.approx(3.396e-6, rel=0.1)


def test_propagate_warns_when_the_trajectory_goes_through_the_earth():
    falling = np.array([6500.0, 0.0, 0.0, 0.0, 5.0, 0.0])  # apogee 6,500 km: it falls through the Earth
    with pytest.warns(RuntimeWarning, match=r"below the earth's surface .* by t = 500.0 s"):
        hj.propagate(falling, np.linspace(0.0, 2000.0, 5), hj.ForceModel())


def test_relativity_advances_the_perigee_by_the_schwarzschild_rate():
    """The secular perigee advance of the Schwarzschild term: 6 pi mu / (c^2 a (1 - e^2)) per orbit (Einstein's
    perihelion precession), from the orbit-averaged argument of perigee with the term on and off."""
    c_km_s = 299792.458
    a, e = 16000.0, 0.5
    x0 = np.asarray(hj.coe_to_rv(np.array([a, e, 0.7, 0.4, 0.3, 0.0]), MU))
    period, orbits, per_orbit = 2 * np.pi * np.sqrt(a**3 / MU), 20, 200
    ts = np.linspace(0.0, orbits * period, orbits * per_orbit + 1)
    mean_argp = []
    for relativity in (False, True):
        traj = hj.propagate(x0, ts, hj.ForceModel(relativity=relativity), rtol=1e-13, atol=1e-13)
        argp = np.unwrap(np.asarray(hj.rv_to_coe(traj, MU))[:, 4])
        mean_argp.append(argp[: orbits * per_orbit].reshape(orbits, per_orbit).mean(axis=1))
    shift = mean_argp[1] - mean_argp[0]
    per_orbit_advance = (shift[-1] - shift[0]) / (orbits - 1)
    assert per_orbit_advance == pytest.approx(6 * np.pi * MU / (c_km_s**2 * a * (1 - e**2)), rel=1e-4)


def test_exponential_density_between_the_knots_is_vallados_formula():
    from homa_jax.dynamics.nongravitational import exponential_density

    # Vallado (2013) Table 8-4, the 400-450 km band: rho0 = 3.725e-12 kg/m^3, H = 58.515 km
    assert float(exponential_density(425.0)) == pytest.approx(3.725e-12 * np.exp(-25.0 / 58.515), rel=1e-12)


def test_a_model_at_another_epoch_reuses_the_compiled_programs(caplog):
    # the tables (4x4 field at the epoch, Earth rotation, DE421 Sun and Moon) are arguments of the
    # compiled programs, not constants in them: a new epoch compiles nothing, and gives that epoch's forces
    import logging

    import jax

    def model(epoch):
        return hj.ForceModel(gravity=(4, 4), third_bodies=("sun", "moon"), drag=hj.Drag(0.01),
                             srp=hj.SolarRadiationPressure(0.01), epoch=epoch, table_span_days=(-0.1, 0.2))

    x0 = np.array([[6878.0, 0.0, 0.0, 0.0, 5.0, 5.8], [0.0, 7200.0, 100.0, -7.4, 0.0, 0.3]])
    ts = np.linspace(0.0, 3600.0, 3)
    first = model("2024-03-01T00:00:00Z")
    hj.propagate(x0, ts, first, solver="tsit5", rtol=1e-9, atol=1e-9)
    hj.propagate_batch(x0, 3600.0, first, step_s=120.0)
    later = [model("2024-06-01T00:00:00Z"), model("2025-01-15T12:00:00Z")]
    with jax.log_compiles(), caplog.at_level(logging.WARNING, logger="jax"):
        caplog.clear()
        outs = [(hj.propagate(x0, ts, m, solver="tsit5", rtol=1e-9, atol=1e-9), hj.propagate_batch(x0, 3600.0, m, step_s=120.0))
                for m in later]
        assert not [r for r in caplog.records if "Finished XLA compilation" in r.getMessage()]
    assert np.abs(np.asarray(outs[0][0]) - np.asarray(outs[1][0])).max() > 1e-3  # the epochs' forces differ
    for m in later:  # the tables as arguments give the forces the same tables give as constants
        y = np.asarray(outs[0][1].states[:, -1])
        as_arguments = jax.jit(lambda m_, y_: m_.acceleration(1800.0, y_))(m, y)
        as_constants = jax.jit(lambda y_: m.acceleration(1800.0, y_))(y)
        np.testing.assert_allclose(as_arguments, as_constants, rtol=1e-14, atol=1e-20)


def test_a_new_tolerance_reuses_the_compiled_program(caplog):
    # rtol and atol are arguments of the program, not part of its key: a sweep compiles once
    x0 = np.array([7000.0, 0.0, 0.0, 0.0, 7.5, 1.0])
    ts = np.linspace(0.0, 6000.0, 3)
    model = hj.ForceModel(gravity="J2", extra=(lambda t, s: 0.0 * s[..., :3],))  # a program of this test's own
    with jax.log_compiles(True), caplog.at_level("WARNING"):
        out = [np.asarray(hj.propagate(x0, ts, model, rtol=tol, atol=tol)) for tol in (1e-8, 1e-11, 1e-13)]
    compiles = [r for r in caplog.records if "Compiling jit(_propagate)" in r.getMessage()]
    assert len(compiles) == 1, [r.getMessage()[:80] for r in compiles]
    # and each tolerance is honoured: the loose one differs from the tight one, more than the middle one does
    assert np.abs(out[0] - out[2]).max() > np.abs(out[1] - out[2]).max() > 0
