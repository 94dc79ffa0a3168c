"""Spherical-harmonic gravity (EIGEN-6S) and the precise Earth rotation, against Orekit, ERFA and scipy."""
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import factorial, lpmv

import homa_jax as hj
from homa_jax.dynamics import geopotential as gp
from homa_jax.dynamics.forces import zonal_potential
from homa_jax.earth_rotation import EarthRotation, eop, gcrf_to_itrf_matrix_erfa

DATA = Path(__file__).parent / "data"
ONE_CM = 1e-5  # km
MAS = np.pi / 648000.0 / 1000.0  # one milliarcsecond in radians
POINTS = jnp.array([[6800.0, 1200.0, 3000.0], [100.0, 200.0, 7000.0], [0.0, 0.0, -7100.0],
                    [7000.0, 0.0, 0.0], [-20000.0, 15000.0, -9000.0]])


def test_normalised_legendre_functions_match_scipy():
    """Pt_nm cos^m(phi) = fully normalised P_nm (no Condon-Shortley phase) for n, m <= 30."""
    n_max = 30
    t = np.array([-0.93, -0.2, 0.0, 0.41, 0.999])
    ours = np.asarray(gp.legendre_functions(jnp.asarray(t), n_max, n_max)) * (1 - t * t)[:, None, None] ** (
        np.arange(n_max + 1) / 2.0)
    for n in range(n_max + 1):
        for m in range(n_max + 1):
            if m > n:
                assert np.all(ours[:, n, m] == 0)
                continue
            norm = np.sqrt((2 - (m == 0)) * (2 * n + 1) * factorial(n - m) / factorial(n + m))
            ref = (-1.0) ** m * lpmv(m, n, t) * norm  # scipy includes the Condon-Shortley phase
            np.testing.assert_allclose(ours[:, n, m], ref, rtol=1e-11, atol=1e-13, err_msg=f"n={n} m={m}")


def test_zonal_field_equals_the_zonal_fast_path():
    f = gp.eigen6s(6)
    C = np.zeros_like(f.C)
    C[:, 0] = f.C[:, 0]
    zonal = gp.GravityField(C, np.zeros_like(C), f.mu, f.radius)
    j = [-f.C[n, 0] * np.sqrt(2 * n + 1) for n in range(2, 7)]
    ref = f.mu / jnp.linalg.norm(POINTS, axis=-1) + zonal_potential(POINTS, f.mu, f.radius, j)
    np.testing.assert_allclose(gp.potential(POINTS, zonal), ref, rtol=1e-15)


def test_acceleration_is_the_gradient_of_the_potential_and_harmonic():
    """The closed-form acceleration against autodiff and finite differences of the potential; its own
    Jacobian (autodiff through the recursion) against the potential's Hessian, whose trace vanishes."""
    f = gp.eigen6s(70)
    a = np.asarray(jax.jit(lambda r: gp.acceleration(r, f))(POINTS))
    pot = jax.jit(lambda r: gp.potential(r, f))
    h = 1e-3  # km
    fd = np.stack([(pot(POINTS + h * e) - pot(POINTS - h * e)) / (2 * h) for e in np.eye(3)], -1)
    np.testing.assert_allclose(a, fd, rtol=0, atol=1e-8 * np.abs(a).max())
    f30 = gp.eigen6s(30)
    a30 = np.asarray(jax.jit(lambda r: gp.acceleration(r, f30))(POINTS))
    grad = np.asarray(jax.jit(jax.grad(lambda r: jnp.sum(gp.potential(r, f30))))(POINTS))
    np.testing.assert_allclose(a30, grad, rtol=0, atol=1e-14 * np.abs(a30).max())
    hess = np.asarray(jax.jit(jax.vmap(jax.hessian(lambda x: gp.potential(x, f30))))(POINTS))
    jac = np.asarray(jax.jit(jax.vmap(jax.jacfwd(lambda x: gp.acceleration(x, f30))))(POINTS))
    np.testing.assert_allclose(jac, hess, rtol=0, atol=1e-13 * np.abs(hess).max())
    laplacian = np.trace(hess, axis1=-2, axis2=-1)
    assert np.all(np.abs(laplacian) < 1e-12 * np.abs(hess).max())  # outside the masses: Laplace


def test_earth_rotation_matches_erfa_c2t06a_within_0_01_mas():
    er = EarthRotation.build("2024-03-01T00:00:00Z", -86400.0, 3 * 86400.0)
    ts = np.linspace(-80000.0, 2.5 * 86400.0, 301)
    jd1, jd2 = hj.time.parse_epoch("2024-03-01T00:00:00Z")
    ours = np.asarray(jax.jit(er.matrix)(ts))
    ref = gcrf_to_itrf_matrix_erfa(np.full_like(ts, jd1), jd2 + ts / 86400.0)
    assert np.abs(ours - ref).max() < 0.01 * MAS
    # and it is the full model: against the JAX core's precession-only frame the gap is about 10"
    coarse = np.asarray(hj.frames.gcrf_to_itrf_matrix("2024-03-01T00:00:00Z", ts))
    assert 1e3 * MAS < np.abs(coarse - ref).max() < 25e3 * MAS


def test_eop_is_continuous_in_ut1_across_a_leap_second_and_refuses_unknown_dates():
    xp, yp, dut1 = eop(np.array([2457753.5, 2457754.5]), np.array([-1e-6, 1e-6]))  # 2017-01-01 leap second
    assert abs((dut1[1] - dut1[0]) - 1.0) < 1e-3
    assert np.all(np.abs(xp) < 1) and np.all(np.abs(yp) < 1)
    with pytest.raises(ValueError, match="Earth orientation data covers"):
        eop(np.array([2400000.5]), np.array([0.0]))


@pytest.mark.parametrize("orbit", ["leo", "homa_table4"])
def test_orekit_two_body_j2_and_20x20_over_one_day(orbit):
    """Orekit 13 references (tests/data/README.md): two-body and J2 within 1 cm; 20x20, alone and with the
    Sun and Moon (DE421 here, DE440 in Orekit), within 5 cm; the full model with Harris-Priester drag and
    SRP within 1 m (the issue asks for 10 m; measured 0.54 m for the LEO, where drag and SRP move it 1.4 km)."""
    d = np.load(DATA / "orekit_geopotential.npz")
    ts, x0 = d["t_s"], d[f"{orbit}_state0"]
    two_body = np.asarray(hj.kepler(x0, ts, float(d["mu_km3_s2"])))
    assert np.linalg.norm(two_body[:, :3] - d[f"{orbit}_two_body"][:, :3], axis=1).max() < ONE_CM
    area, mass, cd, cr = d["area_m2_mass_kg_cd_cr"]
    surfaces = dict(drag=hj.Drag(cd * area / mass), srp=hj.SolarRadiationPressure(cr * area / mass))
    for name, gravity, third, extra, tol in (
            ("j2", (2, 0), (), {}, ONE_CM), ("gravity_20x20", (20, 20), (), {}, 5 * ONE_CM),
            ("gravity_20x20_sun_moon", (20, 20), ("sun", "moon"), {}, 5 * ONE_CM),
            ("full", (20, 20), ("sun", "moon"), surfaces, 100 * ONE_CM)):
        model = hj.ForceModel(gravity=gravity, third_bodies=third, epoch="2024-03-01T00:00:00Z",
                              table_span_days=(-0.1, 1.1), **extra)
        traj = np.asarray(hj.propagate(x0, ts, model, rtol=1e-12, atol=1e-12))
        miss = np.linalg.norm(traj[:, :3] - d[f"{orbit}_{name}"][:, :3], axis=1)
        assert miss.max() < tol, (name, miss.max())


@pytest.mark.parametrize("gravity, message", [
    ((80, 80), "goes to degree 70"),
    ((20, 30), "order <= degree"),
    ((20.0, 20), "two integers"),
])
def test_bad_gravity_fields_are_named(gravity, message):
    with pytest.raises(ValueError, match=message):
        hj.ForceModel(gravity=gravity, epoch="2024-03-01T00:00:00Z")
    with pytest.raises(ValueError, match="Earth's field"):
        hj.ForceModel(central="moon", gravity=(4, 4))


def test_sun_and_moon_tables_and_the_analytic_fallback_against_de421():
    from homa_jax.dynamics import ephemeris as E

    t = np.linspace(0.0, 5 * 86400.0, 41)
    jd1, jd2 = hj.time.parse_epoch("2024-03-01T00:00:00Z")
    tt1, tt2 = hj.time.utc_to_tt(jd1, jd2)
    for name, series, max_deg in (("sun", E.analytic_sun, 0.1), ("moon", E.analytic_moon, 0.1)):
        exact, _ = E.de421_geocentric(name, tt1 + (float(tt2) + t / 86400.0))
        table = E.BodyTable.build(name, "2024-03-01T00:00:00Z", -86400.0, 6 * 86400.0)
        assert np.abs(np.asarray(table.position(t)) - exact).max() < 1e-2  # 10 m (measured ~1 m)
        approx = np.asarray(series(E.centuries_tt("2024-03-01T00:00:00Z", t)))
        cos = np.sum(approx * exact, -1) / np.linalg.norm(approx, axis=-1) / np.linalg.norm(exact, axis=-1)
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < max_deg
        assert np.abs(np.linalg.norm(approx, axis=-1) / np.linalg.norm(exact, axis=-1) - 1).max() < 2e-3
    with pytest.raises(ValueError, match="choose from 'sun', 'moon'"):
        hj.ForceModel(third_bodies=("pluto",))


def test_planets_from_de421_lie_on_their_known_orbits_and_need_de421():
    """Geocentric planet positions minus the geocentric Sun are heliocentric: over two years Venus stays
    within its perihelion and aphelion (0.718-0.728 AU) and Jupiter within its own (4.95-5.46 AU)."""
    from homa_jax.dynamics import ephemeris as E

    au = 149597870.7
    jd = 2460371.0 + np.arange(0.0, 730.0, 15.0)
    sun, _ = E.de421_geocentric("sun", jd)
    for name, (lo, hi) in (("venus", (0.718, 0.729)), ("jupiter", (4.95, 5.46))):
        r, _ = E.de421_geocentric(name, jd)
        d = np.linalg.norm(r - sun, axis=-1) / au
        assert lo < d.min() and d.max() < hi, (name, d.min(), d.max())
    model = hj.ForceModel(third_bodies=("sun", "moon", "jupiter"), epoch="2024-03-01T00:00:00Z",
                          table_span_days=(0.0, 1.0))
    x = jnp.array([7000.0, 0.0, 0.0, 0.0, 7.5, 0.0])
    base = hj.ForceModel(third_bodies=("sun", "moon"), epoch="2024-03-01T00:00:00Z", table_span_days=(0.0, 1.0))
    tide = np.linalg.norm(np.asarray(model.acceleration(0.0, x) - base.acceleration(0.0, x)))
    rj = np.linalg.norm(np.asarray(model.body_position("jupiter", 0.0)))
    # the tidal pull on a LEO lies between 1 and 2 times mu_J r / d^3, depending on the geometry
    assert 0.9 < tide / (hj.JUPITER.mu * 7000.0 / rj**3) < 2.1
    with pytest.raises(ValueError, match="planets need ephemeris='de421'"):
        hj.ForceModel(third_bodies=("mars",), ephemeris="analytic")


def test_harris_priester_density_matches_orekit_and_shadow_is_continuous():
    from homa_jax.dynamics.nongravitational import exponential_density, harris_priester_density
    from homa_jax.dynamics.nongravitational import sunlit_fraction as shadow

    d = np.load(DATA / "orekit_geopotential.npz")
    s = d["hp_density_samples"]
    er = EarthRotation.build("2024-03-01T00:00:00Z", -3600.0, 90000.0)
    r_itrf = np.einsum("nij,nj->ni", np.asarray(jax.jit(er.matrix)(s[:, 0])), s[:, 1:4])
    altitude = jax.jit(hj.frames.itrf_to_geodetic)(r_itrf)[2]
    model = hj.ForceModel(third_bodies=("sun",), epoch="2024-03-01T00:00:00Z", table_span_days=(-0.1, 1.1))
    sun_at_samples = jax.jit(model.body_position, static_argnums=0)("sun", s[:, 0])
    rho = jax.jit(harris_priester_density)(altitude, s[:, 1:4], sun_at_samples, 4.0)
    np.testing.assert_allclose(np.asarray(rho), s[:, 4], rtol=1e-3)
    np.testing.assert_allclose(jax.jit(exponential_density)(jnp.array([400.0, 0.0])), [3.725e-12, 1.225], rtol=1e-12)
    # shadow: full light on the day side, none at the centre of the umbra, a continuous penumbra between
    sun = jnp.array([1.496e8, 0.0, 0.0])
    sunlit_fraction = jax.jit(shadow)
    assert float(sunlit_fraction(jnp.array([7000.0, 0.0, 0.0]), sun)) == 1.0
    assert float(sunlit_fraction(jnp.array([-7000.0, 0.0, 0.0]), sun)) == 0.0
    z = jnp.linspace(6300.0, 6460.0, 400)
    nu = np.asarray(sunlit_fraction(jnp.stack([-7000.0 + 0 * z, 0 * z, z], -1), sun))
    assert nu[0] == 0.0 and nu[-1] == 1.0 and np.all(np.diff(nu) >= -1e-12) and np.abs(np.diff(nu)).max() < 0.05
