import erfa
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import homa_jax as hj
from homa_jax.frames import gcrf_to_itrf_matrix, geodetic_to_itrf, itrf_to_geodetic
from homa_jax.time import epoch_times, gmst, parse_epoch, tai_minus_utc
from conftest import ARCSEC, ONE_MM

EPOCHS = ["1985-03-17T04:00:00Z", "2000-01-01T12:00:00Z", "2016-12-31T23:59:59Z", "2024-01-01T00:00:00Z",
          "2031-06-15T18:30:12.25Z"]


@pytest.mark.parametrize("epoch", EPOCHS)
def test_epoch_parsing_matches_erfa(epoch):
    # compared in TT: ERFA's UTC quasi-Julian date stretches leap-second days to 86401 s, ours does not
    jd1, jd2 = parse_epoch(epoch)
    y, mo, d = int(epoch[:4]), int(epoch[5:7]), int(epoch[8:10])
    hh, mm, ss = int(epoch[11:13]), int(epoch[14:16]), float(epoch[17:-1])
    tt_ref = erfa.taitt(*erfa.utctai(*erfa.dtf2d("UTC", y, mo, d, hh, mm, ss)))
    _, tt = epoch_times((jd1, jd2), 0.0)
    assert abs((tt[0] - tt_ref[0]) + (float(tt[1]) - tt_ref[1])) * 86400 < 1e-6
    tt_edge = hj.time.utc_to_tt(jd1, np.array([jd2]))  # the NumPy edges' conversion is the same, in NumPy
    assert isinstance(tt_edge[1], np.ndarray) and abs(tt_edge[1][0] - float(tt[1])) * 86400 < 1e-9
    assert float(tai_minus_utc(jd1 + jd2)) == erfa.dat(y, mo, d, (jd2 + 0.5) % 1.0)


@pytest.mark.parametrize("epoch", EPOCHS)
def test_gmst_matches_erfa_gmst06(epoch):
    ut1, tt = epoch_times(parse_epoch(epoch), np.array([0.0, 43210.0]))
    ours = np.asarray(gmst(ut1, tt))
    ref = erfa.gmst06(ut1[0], np.asarray(ut1[1]), tt[0], np.asarray(tt[1]))
    assert np.max(np.abs(np.angle(np.exp(1j * (ours - ref))))) < 1e-3 * ARCSEC


@pytest.mark.parametrize("epoch", EPOCHS)
def test_earth_rotation_within_25_arcsec_of_iau2006(epoch):
    # the simplified chain (precession + GMST) against ERFA's full IAU 2006/2000A, UT1 = UTC, no polar motion
    ut1, tt = epoch_times(parse_epoch(epoch), 0.0)
    R = np.asarray(gcrf_to_itrf_matrix(epoch, 0.0))
    ref = erfa.c2t06a(tt[0], float(tt[1]), ut1[0], float(ut1[1]), 0.0, 0.0)
    angle = np.arccos(np.clip((np.trace(R @ ref.T) - 1) / 2, -1, 1))
    assert angle < 25 * ARCSEC


@settings(max_examples=100, deadline=None)
@given(lat=st.floats(-np.pi / 2, np.pi / 2), lon=st.floats(-np.pi, np.pi), alt=st.floats(-100.0, 100000.0))
def test_geodetic_roundtrip_and_erfa(lat, lon, alt):
    r = np.asarray(geodetic_to_itrf(lat, lon, alt))
    la, lo, al = (float(v) for v in itrf_to_geodetic(r))
    assert abs(al - alt) < ONE_MM
    assert abs(la - lat) < 1e-12
    if abs(abs(lat) - np.pi / 2) > 1e-9:
        assert abs(np.angle(np.exp(1j * (lo - lon)))) < 1e-12
    if alt < 2000.0:
        # ERFA's closed form (Fukushima 2006) is meant for points near the ellipsoid: above ~10,000 km it
        # drifts by 1e-11 rad (about 1 mm) while our iteration stays exact (the round trip above)
        e_lon, e_lat, e_alt = erfa.gc2gd(1, r * 1000.0)  # WGS-84
        assert abs(e_lat - la) * np.linalg.norm(r) < ONE_MM / 10 and abs(e_alt / 1000.0 - al) < ONE_MM / 10


def test_ground_track_shape_and_earth_rotation_rate():
    # a geostationary satellite stays over one longitude; the Earth turns 15.04 deg/h under inertial space
    a = (hj.EARTH.mu / hj.EARTH.rotation_rate**2) ** (1 / 3)
    x0 = hj.coe_to_rv(np.array([a, 0.0, 0.0, 0.0, 0.0, 0.0]), hj.EARTH.mu)
    ts = np.linspace(0.0, 86164.0, 25)
    traj = hj.kepler(x0, ts, hj.EARTH.mu)
    lat, lon, alt = hj.geodetic(traj, "2024-01-01T00:00:00Z", ts)
    assert lat.shape == lon.shape == alt.shape == (25,)
    assert np.max(np.abs(np.angle(np.exp(1j * np.radians(lon - lon[0]))))) < np.radians(0.01)
    # the GCRF equator is tilted from the equator of 2024 by 24 years of precession, ~0.134 deg
    assert 0.12 < np.max(np.abs(lat)) < 0.15
    inertial = np.tile(np.array([7000.0, 0, 0, 0, 0, 0]), (2, 1))
    _, lon2, _ = hj.geodetic(inertial, "2024-01-01T00:00:00Z", np.array([0.0, 3600.0]))
    assert abs(float((lon2[0] - lon2[1]) % 360) - 15.041) < 1e-3


def test_ground_tracks_and_elements_of_any_length_share_one_compiled_program():
    # a report asks for a few burns and for tens of thousands of samples: fixed chunks serve them all
    import jax

    compiled, counting = [], [True]

    def listen(event, _seconds, **_):
        if counting[0] and event.endswith("backend_compile_duration"):
            compiled.append(event)
    jax.monitoring.register_event_duration_secs_listener(listen)
    epoch = "2029-02-03T04:05:06Z"  # an epoch no other test uses: its program is compiled here
    rng = np.random.default_rng(3)
    states = np.concatenate([rng.uniform(-8000, 8000, (9000, 3)), rng.uniform(-7, 7, (9000, 3))], axis=1)
    ts = np.linspace(0.0, 86400.0, 9000)
    first = hj.geodetic(states[:5], epoch, ts[:5])
    elements = hj.rv_to_coe(states[:5], hj.EARTH.mu)
    after_first = len(compiled)
    whole = hj.geodetic(states, epoch, ts)  # three chunks
    middle = hj.geodetic(states[:700, :3], epoch, ts[:700])  # positions alone
    all_elements = hj.rv_to_coe(states, hj.EARTH.mu)
    counting[0] = False
    assert after_first >= 1 and len(compiled) == after_first  # the new epoch compiled, nothing after it
    for a, b, c in zip(first, whole, middle):
        np.testing.assert_array_equal(a, b[:5])
        np.testing.assert_array_equal(c, b[:700])
    np.testing.assert_array_equal(elements, all_elements[:5])
    assert whole[0].shape == (9000,) and all_elements.shape == (9000, 6)


@pytest.mark.parametrize("bad, match", [("2024-13-01T00:00:00Z", "month"), ("yesterday", "ISO"),
                                        ("1960-01-01T00:00:00Z", "1972"), ("2024-01-01T25:00:00Z", "range")])
def test_bad_epochs_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        parse_epoch(bad)
