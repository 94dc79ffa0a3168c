import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import homa_jax as hj

MU = hj.EARTH.mu
deg = np.radians
# jitted once, so that hypothesis runs hundreds of examples quickly
coe_to_rv, rv_to_coe = jax.jit(hj.coe_to_rv), jax.jit(hj.rv_to_coe)
rv_to_equinoctial, equinoctial_to_rv = jax.jit(hj.rv_to_equinoctial), jax.jit(hj.equinoctial_to_rv)
coe_to_equinoctial = jax.jit(hj.coe_to_equinoctial)


def angle_diff(a, b):
    return np.abs(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b)))))


def test_homa_sec5_1_orbit_analysis():
    # Shirazi et al. 2021, Sec. 5.1: printed to 5 significant figures
    x = hj.coe_to_rv(np.array([14000.0, 0.5, deg(60), deg(80), deg(10), deg(170)]), MU)
    np.testing.assert_allclose(x[:3], [-3592, -20371, 0], atol=1.0)
    np.testing.assert_allclose(x[3:], [1.4471, -0.79836, -2.7085], atol=1e-4)
    assert abs(float(jnp.linalg.norm(x[:3])) - 20685) < 1.0
    assert abs(float(jnp.linalg.norm(x[3:])) - 3.1729) < 1e-4
    assert abs(float(hj.period(14000.0, MU)) - 16486) < 1.0


def test_curtis_ex4_3():
    # Curtis, Orbital Mechanics for Engineering Students, Example 4.3 (mu = 398600)
    x = np.array([-6045.0, -3490.0, 2500.0, -3.457, 6.618, 2.533])
    a, e, i, raan, argp, nu = np.asarray(hj.rv_to_coe(x, 398600.0))
    h = np.linalg.norm(np.cross(x[:3], x[3:]))
    assert abs(h - 58310) < 5  # printed to 4 significant figures
    assert abs(e - 0.1712) < 1e-4
    np.testing.assert_allclose(np.degrees([i, raan, argp, nu]), [153.2, 255.3, 20.07, 28.45], atol=0.05)
    assert abs(a - 8788) < 1
    assert abs(float(hj.period(a, 398600.0)) / 3600 - 2.278) < 1e-3


angles = st.floats(0.0, 2 * np.pi - 1e-9)
ecc = st.one_of(st.floats(0.0, 0.95), st.sampled_from([0.0, 1e-12, 1e-9, 1e-6]))
inc = st.one_of(st.floats(0.0, np.pi), st.sampled_from([0.0, 1e-12, 1e-8, np.pi]))


@settings(max_examples=300, deadline=None)
@given(a=st.floats(6600.0, 50000.0), e=ecc, i=inc, raan=angles, argp=angles, nu=angles)
def test_roundtrip_classical_elliptic(a, e, i, raan, argp, nu):
    x = coe_to_rv(np.array([a, e, i, raan, argp, nu]), MU)
    y = coe_to_rv(rv_to_coe(x, MU), MU)
    np.testing.assert_allclose(y[:3], x[:3], atol=1e-9 * a)
    np.testing.assert_allclose(y[3:], x[3:], atol=1e-9 * float(jnp.linalg.norm(x[3:])))


@settings(max_examples=200, deadline=None)
@given(a=st.floats(-60000.0, -7000.0), e=st.floats(1.05, 4.0), i=inc, raan=angles, argp=angles,
       frac=st.floats(-0.9, 0.9))
def test_roundtrip_classical_hyperbolic(a, e, i, raan, argp, frac):
    nu = frac * np.arccos(-1.0 / e)  # inside the asymptotes
    x = coe_to_rv(np.array([a, e, i, raan, argp, nu]), MU)
    coe = rv_to_coe(x, MU)
    assert coe[0] < 0 and coe[1] > 1
    y = coe_to_rv(coe, MU)
    scale = float(jnp.linalg.norm(x[:3]))
    np.testing.assert_allclose(y[:3], x[:3], atol=1e-9 * scale)
    np.testing.assert_allclose(y[3:], x[3:], atol=1e-9 * float(jnp.linalg.norm(x[3:])))


@settings(max_examples=300, deadline=None)
@given(a=st.floats(6600.0, 50000.0), e=ecc, i=st.floats(0.0, np.pi - 1e-3), raan=angles, argp=angles, nu=angles)
def test_roundtrip_equinoctial(a, e, i, raan, argp, nu):
    coe = np.array([a, e, i, raan, argp, nu])
    x = coe_to_rv(coe, MU)
    eq = np.asarray(rv_to_equinoctial(x, MU))
    expected = np.asarray(coe_to_equinoctial(coe))
    assert abs(eq[0] - expected[0]) < 1e-9 * a
    np.testing.assert_allclose(eq[1:5], expected[1:5], atol=1e-9)
    assert angle_diff(eq[5], expected[5]) < 1e-9
    y = equinoctial_to_rv(eq, MU)
    np.testing.assert_allclose(y[:3], x[:3], atol=1e-9 * a)
    np.testing.assert_allclose(y[3:], x[3:], atol=1e-9 * float(jnp.linalg.norm(x[3:])))


def test_equinoctial_describes_a_parabola():
    # p = 10000 km, e = 1 (f = 1, g = 0): energy zero
    x = hj.equinoctial_to_rv(np.array([10000.0, 1.0, 0.0, 0.1, 0.2, 0.5]), MU)
    energy = 0.5 * jnp.sum(x[3:] ** 2) - MU / jnp.linalg.norm(x[:3])
    assert abs(float(energy)) < 1e-12
    np.testing.assert_allclose(hj.rv_to_equinoctial(x, MU), [10000.0, 1.0, 0.0, 0.1, 0.2, 0.5], atol=1e-9)


def test_conventions_circular_and_equatorial():
    # circular inclined: argp = 0, nu = argument of latitude
    c = hj.rv_to_coe(hj.coe_to_rv(np.array([7000.0, 0.0, deg(30), deg(40), deg(0), deg(50)]), MU), MU)
    np.testing.assert_allclose(c[3:], [deg(40), 0.0, deg(50)], atol=1e-9)
    # elliptic equatorial: raan = 0, argp = longitude of periapsis
    c = hj.rv_to_coe(hj.coe_to_rv(np.array([7000.0, 0.1, 0.0, deg(40), deg(30), deg(50)]), MU), MU)
    np.testing.assert_allclose(c[3:], [0.0, deg(70), deg(50)], atol=1e-9)
    # circular equatorial: true longitude
    c = hj.rv_to_coe(hj.coe_to_rv(np.array([7000.0, 0.0, 0.0, deg(40), deg(30), deg(50)]), MU), MU)
    np.testing.assert_allclose(c[3:], [0.0, 0.0, deg(120)], atol=1e-9)
    assert np.all(np.isfinite(c))


def test_elements_batch_shapes_and_jit():
    coe = np.tile([8000.0, 0.1, 0.5, 1.0, 2.0, 3.0], (4, 3, 1))
    x = jax.jit(hj.coe_to_rv)(coe, MU)
    assert x.shape == (4, 3, 6) and x.dtype == jnp.float64
    assert hj.rv_to_coe(x, MU).shape == (4, 3, 6)
    assert hj.rv_to_equinoctial(x, MU).shape == (4, 3, 6)


def test_float32_input_gives_float64():
    x = hj.coe_to_rv(np.array([8000.0, 0.1, 0.5, 1.0, 2.0, 3.0], dtype=np.float32), MU)
    assert x.dtype == jnp.float64


@pytest.mark.parametrize("coe, match", [
    ([7000.0, 1.2, 0, 0, 0, 0], "hyperbola"),
    ([-7000.0, 0.5, 0, 0, 0, 0], "ellipse"),
    ([7000.0, -0.1, 0, 0, 0, 0], "eccentricity"),
    ([7000.0, 1.0, 0, 0, 0, 0], "parabola"),
    ([7000.0, np.nan, 0, 0, 0, 0], "NaN"),
    ([-7000.0, 2.0, 0, 0, 0, 3.0], "asymptotes"),
    ([7000.0, 0.01, np.radians(200.0), 0, 0, 0], r"inclination must be in \[0, 180\] deg"),
])
def test_validate_coe_rejects_bad_elements(coe, match):
    with pytest.raises(ValueError, match=match):
        hj.validate_coe(np.array(coe))
    with pytest.raises(ValueError, match=match):  # the same check when called from Python
        hj.coe_to_rv(np.array(coe), MU)


def test_public_functions_refuse_a_wrong_last_axis_and_a_bad_mu():
    with pytest.raises(ValueError, match=r"coe must have shape \(..., 6\), got shape \(5,\)"):
        hj.coe_to_rv(np.ones(5), MU)
    with pytest.raises(ValueError, match=r"state must have shape \(..., 6\), got shape \(4,\)"):
        hj.kepler(np.full(4, 7000.0), 10.0, MU)
    with pytest.raises(ValueError, match=r"state must have shape \(..., 6\)"):
        hj.rv_to_coe(np.ones((3, 5)), MU)
    with pytest.raises(ValueError, match="mu must be positive"):
        hj.coe_to_rv(np.array([7000.0, 0.1, 0.5, 0, 0, 0]), -MU)


def test_validate_coe_rejects_wrong_shape():
    with pytest.raises(ValueError, match="shape"):
        hj.validate_coe(np.zeros(5))


def test_impossible_elements_give_nan_inside_jit():
    x = jax.jit(hj.coe_to_rv)(np.array([7000.0, 1.5, 0, 0, 0, 0]), MU)
    assert np.all(np.isnan(x))
