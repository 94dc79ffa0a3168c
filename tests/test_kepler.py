import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import homa_jax as hj
from conftest import ONE_METRE, ONE_MM

MU = hj.EARTH.mu
deg = np.radians
kepler = jax.jit(hj.kepler)

CASES = {
    "homa_sec5_1": [14000.0, 0.5, deg(60), deg(80), deg(10), deg(170)],
    "leo_circular": [6778.0, 0.0, deg(51.6), deg(10), 0.0, deg(20)],
    "molniya": [26600.0, 0.74, deg(63.4), deg(30), deg(270), deg(5)],
    "hyperbolic": [-20000.0, 1.4, deg(30), deg(40), deg(50), deg(10)],
}


def _two_body_rhs(t, y):
    r = y[:3]
    return np.concatenate([y[3:], -MU * r / np.linalg.norm(r) ** 3])


@pytest.mark.parametrize("name", CASES)
def test_kepler_matches_tight_numerical_integration(name):
    x0 = np.asarray(hj.coe_to_rv(np.array(CASES[name]), MU))
    dt = 30000.0
    ref = solve_ivp(_two_body_rhs, (0, dt), x0, method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    x = np.asarray(kepler(x0, dt, MU))
    assert np.linalg.norm(x[:3] - ref[:3]) < 10 * ONE_MM
    assert np.linalg.norm(x[3:] - ref[3:]) < 1e-8


@pytest.mark.parametrize("name", CASES)
@pytest.mark.parametrize("dt", [1.0, 5000.0, -7000.0, 1e6])
def test_kepler_forward_then_back(name, dt):
    x0 = np.asarray(hj.coe_to_rv(np.array(CASES[name]), MU))
    x1 = kepler(x0, dt, MU)
    x2 = np.asarray(kepler(x1, -dt, MU))
    np.testing.assert_allclose(x2[:3], x0[:3], atol=1e-9 * np.linalg.norm(x0[:3]))
    np.testing.assert_allclose(x2[3:], x0[3:], atol=1e-9 * np.linalg.norm(x0[3:]))


@pytest.mark.parametrize("name", CASES)
def test_kepler_conserves_energy_and_angular_momentum(name):
    x0 = hj.coe_to_rv(np.array(CASES[name]), MU)
    xs = kepler(jnp.broadcast_to(x0, (50, 6)), jnp.linspace(-1e5, 1e5, 50), MU)
    energy = 0.5 * jnp.sum(xs[:, 3:] ** 2, -1) - MU / jnp.linalg.norm(xs[:, :3], axis=-1)
    h = jnp.cross(xs[:, :3], xs[:, 3:])
    e0 = 0.5 * jnp.sum(x0[3:] ** 2) - MU / jnp.linalg.norm(x0[:3])
    np.testing.assert_allclose(energy, e0, rtol=1e-11)
    np.testing.assert_allclose(h, jnp.broadcast_to(jnp.cross(x0[:3], x0[3:]), h.shape), rtol=1e-11, atol=1e-6)


def test_kepler_parabolic_orbit():
    # parabola: v = sqrt(2 mu / r); compare with Barker's equation for the time from periapsis
    rp = 7000.0
    x0 = np.array([rp, 0.0, 0.0, 0.0, np.sqrt(2 * MU / rp), 0.0])
    nu = deg(100)
    D = np.tan(nu / 2)
    dt = np.sqrt(2 * rp**3 / MU) * (D + D**3 / 3)  # Barker (Vallado eq. 2-46, p = 2 rp)
    x = np.asarray(kepler(x0, dt, MU))
    r_expected = 2 * rp / (1 + np.cos(nu))
    np.testing.assert_allclose(np.linalg.norm(x[:3]), r_expected, atol=ONE_METRE)
    np.testing.assert_allclose(np.arctan2(x[1], x[0]), nu, atol=1e-10)


def test_kepler_gradient_against_central_differences():
    x0 = np.asarray(hj.coe_to_rv(np.array(CASES["molniya"]), MU))
    dt = 12345.0
    jac = np.asarray(jax.jacfwd(kepler, argnums=(0, 1))(x0, dt, MU)[0])
    jac_rev = np.asarray(jax.jacrev(kepler)(x0, dt, MU))
    np.testing.assert_allclose(jac, jac_rev, rtol=1e-10, atol=1e-12)
    scale = np.array([1.0, 1.0, 1.0, 1e-3, 1e-3, 1e-3])
    fd = np.zeros((6, 6))
    for j in range(6):
        h = 1e-3 * scale[j]
        e = np.zeros(6)
        e[j] = h
        fd[:, j] = (np.asarray(kepler(x0 + e, dt, MU)) - np.asarray(kepler(x0 - e, dt, MU))) / (2 * h)
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-9 * np.abs(jac).max())
    # d/d(dt) is the velocity and acceleration at the end
    dxdt = np.asarray(jax.jacfwd(kepler, argnums=1)(x0, dt, MU))
    x1 = np.asarray(kepler(x0, dt, MU))
    np.testing.assert_allclose(dxdt[:3], x1[3:], rtol=1e-10)
    np.testing.assert_allclose(dxdt[3:], -MU * x1[:3] / np.linalg.norm(x1[:3]) ** 3, rtol=1e-9)


def test_kepler_vmap_shapes():
    x0 = hj.coe_to_rv(np.array(CASES["homa_sec5_1"]), MU)
    xs = jnp.broadcast_to(x0, (7, 3, 6))
    assert kepler(xs, 100.0, MU).shape == (7, 3, 6)
    assert kepler(x0, jnp.linspace(0, 1e4, 11), MU).shape == (11, 6)
    assert jax.vmap(hj.kepler, in_axes=(0, 0, None))(xs[:, 0], jnp.arange(7.0), MU).shape == (7, 6)


def test_kepler_jit_does_not_recompile(caplog):
    f = jax.jit(hj.kepler)
    x0 = hj.coe_to_rv(np.array(CASES["leo_circular"]), MU)
    f(x0, 10.0, MU)
    x1 = x0 * 1.01
    with jax.log_compiles(True), caplog.at_level("WARNING"):
        f(x1, 20.0, MU)
    assert not [r for r in caplog.records if "Compiling" in r.getMessage()]


def test_kepler_zero_position_gives_nan():
    assert np.all(np.isnan(kepler(np.array([0.0, 0, 0, 1, 0, 0]), 10.0, MU)))


def test_calls_from_python_compile_one_program_per_padded_batch_size(caplog):
    # batches of 5..8 lanes share the program padded to 8 lanes; the results are those of the jitted kepler
    x0 = np.asarray(hj.coe_to_rv(np.array(CASES["molniya"]), MU))
    with jax.log_compiles(True), caplog.at_level("WARNING"):
        out = [hj.kepler(x0, np.linspace(100.0, 9000.0, n), MU) for n in (5, 6, 7, 8)]
    compiles = [r for r in caplog.records if "Compiling" in r.getMessage() and "_kepler" in r.getMessage()]
    assert len(compiles) == 1, [r.getMessage()[:80] for r in compiles]
    for n, x in zip((5, 6, 7, 8), out):
        assert x.shape == (n, 6)
        np.testing.assert_allclose(x, kepler(x0, np.linspace(100.0, 9000.0, n), MU), rtol=1e-14, atol=1e-12)
    assert hj.kepler(x0[None], 10.0, MU).shape == (1, 6) and hj.kepler(x0, 10.0, MU).shape == (6,)
