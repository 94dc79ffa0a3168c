import jax
import numpy as np
from hypothesis import given, settings, strategies as st

import homa_jax as hj


def test_vallado_example_2_1_kepler_equation():
    # Vallado, Fundamentals of Astrodynamics and Applications, Example 2-1: M = 235.4 deg, e = 0.4
    E = hj.mean_to_eccentric(np.radians(235.4), 0.4)
    assert abs(np.degrees(float(E)) - 220.512074767522) < 1e-9


def test_curtis_example_3_2():
    # Curtis, Example 3.2: e = 0.37255, M = 3.6029 rad gives E = 3.4794 rad
    assert abs(float(hj.mean_to_eccentric(3.6029, 0.37255)) - 3.4794) < 1e-4


def test_kepler_equation_solved_elliptic_on_a_dense_grid():
    # every (M, e) on a 400 x 200 grid, e up to 0.9999, M over several turns (one vectorised call)
    M, e = np.meshgrid(np.linspace(-20.0, 20.0, 400), np.concatenate([np.linspace(0, 0.99, 199), [0.9999]]))
    E = np.asarray(hj.mean_to_eccentric(M, e))
    assert np.max(np.abs(E - e * np.sin(E) - M)) < 1e-12


def test_kepler_equation_solved_hyperbolic_on_a_dense_grid():
    M, e = np.meshgrid(np.linspace(-50.0, 50.0, 400), np.geomspace(1.0001, 20.0, 200))
    H = np.asarray(hj.mean_to_hyperbolic(M, e))
    assert np.max(np.abs(e * np.sinh(H) - H - M) / (1 + np.abs(M))) < 1e-12


true_to_mean, mean_to_true = jax.jit(hj.true_to_mean), jax.jit(hj.mean_to_true)


@settings(max_examples=200, deadline=None)
@given(nu=st.floats(-3.1, 3.1), e=st.one_of(st.floats(0.0, 0.99), st.floats(1.01, 5.0)))
def test_true_mean_roundtrip(nu, e):
    if e > 1 and abs(nu) >= 0.999 * np.arccos(-1 / e):
        return
    assert abs(float(mean_to_true(true_to_mean(nu, e), e)) - nu) < 1e-10


def test_kepler_equation_gradient_is_implicit():
    # dE/dM = 1/(1 - e cos E), dE/de = sin E/(1 - e cos E)
    M, e = 1.3, 0.7
    E = float(hj.mean_to_eccentric(M, e))
    dM, de = jax.grad(hj.mean_to_eccentric, argnums=(0, 1))(M, e)
    np.testing.assert_allclose([dM, de], [1 / (1 - e * np.cos(E)), np.sin(E) / (1 - e * np.cos(E))], rtol=1e-12)
    dH = jax.grad(hj.anomalies.mean_to_hyperbolic)(2.0, 1.5)
    H = float(hj.anomalies.mean_to_hyperbolic(2.0, 1.5))
    assert abs(float(dH) - 1 / (1.5 * np.cosh(H) - 1)) < 1e-12


def test_flight_path_angle_zero_at_apsides_and_max_between():
    e = 0.7
    assert abs(float(hj.flight_path_angle(0.0, e))) < 1e-15
    assert abs(float(hj.flight_path_angle(np.pi, e))) < 1e-15
    # maximum at nu = arccos(-e): gamma = arcsin(e)
    assert abs(float(hj.flight_path_angle(np.arccos(-e), e)) - np.arcsin(e)) < 1e-12


def test_wrong_conic_gives_nan():
    assert np.isnan(hj.mean_to_eccentric(1.0, 1.2))
    assert np.isnan(hj.mean_to_hyperbolic(1.0, 0.5))
