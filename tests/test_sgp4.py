"""TLE/OMM reading and writing, SGP4 propagation and TEME frames against published references."""
import json
from importlib.resources import files

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from sgp4.api import WGS72, Satrec
from sgp4 import omm as sgp4_omm

import homa_jax as hj
from homa_jax import sgp4 as hs

KM_PRINTED = 1e-8    # one unit in the last digit that tcppver.out prints for positions (km)
KMS_PRINTED = 1e-9   # ... and for velocities (km/s)
ONE_CM = 1e-5        # km

# IRIDIUM 162 as the HOMA paper prints it (Table 3, explicit signs) and in the usual spelling.
IRIDIUM_SIGNED = ("1 43482U 18047G   18177.64341180 +.00000099 +00000-0 +23569-4 0  9999",
                  "2 43482 086.4507 225.5608 0002381 102.6517 257.4950 14.43275512005031")
IRIDIUM_PLAIN = ("1 43482U 18047G   18177.64341180  .00000099  00000-0  23569-4 0  9999",
                 "2 43482  86.4507 225.5608 0002381 102.6517 257.4950 14.43275512005031")


def _fixed(line):
    """The line with its checksum recomputed (to test one problem at a time)."""
    return line[:68] + str(hs.checksum(line))


def _verification_set():
    """(line1, line2, (start, stop, step)) of SGP4-VER.TLE and the printed rows of tcppver.out per satellite."""
    tle_lines = (files("sgp4") / "SGP4-VER.TLE").read_text().splitlines()
    cases = [(line, tle_lines[i + 1][:69], [float(x) for x in tle_lines[i + 1][69:].split()])
             for i, line in enumerate(tle_lines) if line.startswith("1 ")]
    blocks = []
    for line in (files("sgp4") / "tcppver.out").read_text().replace("\r", "").splitlines():
        if line.endswith("xx"):
            blocks.append((int(line.split()[0]), []))
        else:
            blocks[-1][1].append([float(x) for x in line.split()[:7]])
    return cases, blocks


def _testcpp_times(start, stop, step):
    """The times Vallado's testcpp prints: 0, then start..stop by step (0 once), then stop if missed."""
    times, t = [0.0], start
    while t <= stop:
        if not (t == start == 0.0):
            times.append(t)
        t += step
    if t - stop < step - 1e-6:
        times.append(stop)
    return np.array(times)


def test_vallado_verification_set_through_own_reader():
    """Vallado et al. 2006 (AIAA 2006-6753): every case and time of tcppver.out, and the error codes."""
    cases, blocks = _verification_set()
    assert len(cases) == len(blocks) == 33
    first_errors = []
    for (line1, line2, (start, stop, step)), (satnum, rows) in zip(cases, blocks):
        if satnum in (33333, 33334, 33335):  # the file's deliberately wrong checksums
            with pytest.raises(hs.TLEError, match="checksum"):
                hs.parse_tle(line1, line2)
        tle = hs.parse_tle(line1, line2, verify_checksum=satnum not in (33333, 33334, 33335))
        assert tle.satnum == satnum
        times = _testcpp_times(start, stop, step)
        r, v, codes = hs.propagate_with_codes(hs.load(tle), times)
        r, v, codes = r[0], v[0], codes[0]
        n_ok = int(np.argmax(codes != 0)) if codes.any() else len(times)
        if codes.any():
            first_errors.append((satnum, int(codes[n_ok])))
        rows = np.array(rows)
        if n_ok == 0:  # testcpp repeats the previous satellite's data line when t = 0 already fails
            assert len(rows) == 1
            continue
        assert len(rows) == n_ok, satnum
        np.testing.assert_allclose(rows[:, 0], times[:n_ok], rtol=0, atol=1e-8)  # printed with 8 decimals
        atol_km = KM_PRINTED
        if times.max() > 1e6:
            # SL-12 R/B 1.8 million minutes out: here python-sgp4's compiled SGP4 itself (sgp4_tsince on
            # its own reader's record) differs from the file by up to 1.2e-7 km (1.5e-12 relative, float
            # round-off of the deep-space integrator on another machine); ours equals python-sgp4's.
            reference = Satrec.twoline2rv(line1, line2)
            own = np.array([reference.sgp4_tsince(t)[1] for t in times[:n_ok]])
            np.testing.assert_allclose(r[:n_ok], own, rtol=0, atol=1e-9)
            atol_km = 2e-12 * np.abs(rows[:, 1:4]).max()
        np.testing.assert_allclose(r[:n_ok], rows[:, 1:4], rtol=0, atol=atol_km, err_msg=str(satnum))
        np.testing.assert_allclose(v[:n_ok], rows[:, 4:7], rtol=0, atol=KMS_PRINTED, err_msg=str(satnum))
    # decayed (6), eccentricity (1, 3), semi-latus rectum (4): the list python-sgp4's own test expects
    assert [c for _, c in first_errors] == [1, 1, 6, 6, 4, 3, 6]
    assert [s for s, _ in first_errors] == [22312, 28350, 28872, 29141, 33333, 33334, 20413]


def test_iridium_162_both_spellings_are_one_record():
    signed, plain = hs.parse_tle(*IRIDIUM_SIGNED), hs.parse_tle(*IRIDIUM_PLAIN)
    assert signed == plain
    assert signed.bstar == 2.3569e-5 and signed.inclination_deg == 86.4507 and signed.eccentricity == 2.381e-4
    assert signed.epoch_year == 2018 and signed.rev_number == 503 and signed.element_number == 999
    assert plain.to_lines()[0] == IRIDIUM_PLAIN[0] and plain.to_lines(signed=True)[0] == IRIDIUM_SIGNED[0]
    assert hs.parse_tle(*plain.to_lines()) == plain  # rev number written "  503" rather than "00503"
    ra, _ = hs.propagate(hs.load(*IRIDIUM_SIGNED), [0.0, 100.0])
    reference = Satrec.twoline2rv(*IRIDIUM_PLAIN)  # python-sgp4's own reader
    for k, t in enumerate([0.0, 100.0]):
        _, rr, _ = reference.sgp4_tsince(t)
        np.testing.assert_allclose(ra[0, k], rr, rtol=0, atol=1e-9)


@pytest.mark.parametrize("line1, line2, message", [
    (IRIDIUM_PLAIN[0][:-1] + "0", IRIDIUM_PLAIN[1], "line 1 checksum is 0, the characters give 9"),
    (IRIDIUM_PLAIN[0][:-2] + "9", IRIDIUM_PLAIN[1], "line 1 has 68 characters"),
    (IRIDIUM_PLAIN[0], _fixed(IRIDIUM_PLAIN[1].replace("43482", "43483")), "catalogue numbers differ"),
    (IRIDIUM_PLAIN[0], IRIDIUM_PLAIN[1].replace(" 86.4507", "186.4507"), "line 2 checksum is 1, .* give 2"),
    (IRIDIUM_PLAIN[0], _fixed(IRIDIUM_PLAIN[1].replace(" 86.4507", "186.4507")), "inclination 186.4507 deg"),
    (IRIDIUM_PLAIN[0], _fixed(IRIDIUM_PLAIN[1].replace("0002381", "0.02381")), "field 'eccentricity'"),
    (_fixed(IRIDIUM_PLAIN[0].replace("18177.", "18377.")), IRIDIUM_PLAIN[1], "epoch day 377.6434118 is outside 1 ... 366 of 2018"),
    (IRIDIUM_PLAIN[0].replace("U", "\u00dc"), IRIDIUM_PLAIN[1], "non-ASCII"),
])
def test_bad_lines_name_the_problem(line1, line2, message):
    with pytest.raises(hs.TLEError, match=message):
        hs.parse_tle(line1, line2, source="cat.tle", lineno=7)


def test_error_names_file_and_line(tmp_path):
    path = tmp_path / "cat.tle"
    bad = IRIDIUM_PLAIN[1][:30] + "9" + IRIDIUM_PLAIN[1][31:]
    path.write_text(f"# comment\nIRIDIUM 162\n{IRIDIUM_PLAIN[0]}\n{bad}\n")
    with pytest.raises(hs.TLEError, match=r"cat.tle, line 4: line 2 checksum"):
        hs.load(path)


def test_catalogue_three_line_alpha5_and_skip_report(tmp_path):
    alpha5 = hs.from_mean_elements(satnum=123456, epoch="2024-03-01T12:00:00Z", inclination_deg=53.0,
                                   raan_deg=10.0, eccentricity=0.0001, argp_deg=90.0, mean_anomaly_deg=270.0,
                                   mean_motion_rev_day=15.1, bstar=1e-4, name="ALPHA FIVE")
    assert alpha5.to_lines()[0][2:7] == "C3456"
    broken = IRIDIUM_PLAIN[0][:20] + "x" + IRIDIUM_PLAIN[0][21:]
    text = (f"0 IRIDIUM 162\n{IRIDIUM_PLAIN[0]}\n{IRIDIUM_PLAIN[1]}\nBROKEN\n{broken}\n{IRIDIUM_PLAIN[1]}\n"
            + alpha5.to_text())
    path = tmp_path / "catalogue.txt"
    path.write_text(text)
    with pytest.raises(hs.TLEError, match="line 5"):
        hs.load(path)
    with pytest.warns(UserWarning, match="skipped 1 bad entries"):
        sats = hs.load(path, on_error="skip")
    assert sats.names == ["IRIDIUM 162", "ALPHA FIVE"] and list(sats.satnums) == [43482, 123456]
    assert len(sats.rejected) == 1 and sats.rejected[0].lineno == 5
    assert len(sats.find("ALPHA FIVE")) == 1 and sats.find(43482).tles[0].name == "IRIDIUM 162"
    assert sats[1].satnums[0] == 123456 and len(sats[:1]) == 1


VALID_LINES = [IRIDIUM_PLAIN] + [(l1, l2) for l1, l2, _ in _verification_set()[0] if l1[2:7] < "33333"]


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(VALID_LINES), st.integers(0, 1), st.integers(0, 68),
       st.sampled_from(list("0123456789 +-.ABXZe")))
def test_corrupted_character_is_an_error_or_the_same_satellite(lines, which, column, char):
    original = hs.parse_tle(*lines)
    corrupted = list(lines)
    corrupted[which] = lines[which][:column] + char + lines[which][column + 1:]
    try:
        read = hs.parse_tle(*corrupted)
    except hs.TLEError:
        return
    assert read.orbit_fields() == original.orbit_fields()


@settings(max_examples=100, deadline=None)
@given(st.sampled_from(VALID_LINES), st.integers(0, 1), st.integers(0, 68), st.booleans())
def test_inserted_or_deleted_character_is_an_error(lines, which, column, insert):
    corrupted = list(lines)
    text = lines[which]
    corrupted[which] = text[:column] + "7" + text[column:] if insert else text[:column] + text[column + 1:]
    with pytest.raises(hs.TLEError):
        hs.parse_tle(*corrupted)


def test_tle_from_mean_elements_is_read_back_by_python_sgp4():
    tle = hs.from_mean_elements(satnum=90001, epoch="2024-01-01T06:00:00Z", inclination_deg=97.8,
                                raan_deg=-20.0, eccentricity=0.00123, argp_deg=45.0, mean_anomaly_deg=400.0,
                                semi_major_axis_km=7078.0, bstar=3.1e-5, mean_motion_dot=1.2e-6, name="MANUAL")
    assert tle.raan_deg == 340.0 and tle.mean_anomaly_deg == 40.0
    l1, l2 = tle.to_lines()
    assert hs.checksum(l1) == int(l1[-1]) and hs.checksum(l2) == int(l2[-1])
    assert hs.parse_tle(l1, l2, "MANUAL") == tle
    ours, theirs = hs.satrec_from_tle(tle), Satrec.twoline2rv(l1, l2)
    for t in (0.0, 720.0, -300.0):
        np.testing.assert_allclose(ours.sgp4_tsince(t)[1], theirs.sgp4_tsince(t)[1], rtol=0, atol=1e-9)
    n = np.sqrt(398600.8 / 7078.0**3) * 86400 / (2 * np.pi)
    assert abs(tle.mean_motion_rev_day - n) < 1e-8
    with pytest.raises(ValueError, match="exactly one"):
        hs.from_mean_elements(satnum=1, epoch="2024-01-01T00:00:00Z", inclination_deg=1, raan_deg=0,
                              eccentricity=0, argp_deg=0, mean_anomaly_deg=0)


@pytest.mark.parametrize("suffix", [".xml", ".json", ".csv"])
def test_omm_round_trip_and_python_sgp4_reads_ours(tmp_path, suffix):
    tles = [hs.parse_tle(*IRIDIUM_PLAIN, "IRIDIUM 162")] + [hs.parse_tle(l1, l2) for l1, l2, _ in
                                                             _verification_set()[0][:5]]
    path = hs.write_omm(tles, tmp_path / f"sats{suffix}")
    back = hs.load(path)
    assert [t.orbit_fields() for t in back.tles] == [t.orbit_fields() for t in tles]
    assert back.tles[0].name == "IRIDIUM 162" and back.tles[0].intl_designator == "18047G"
    # python-sgp4 parses XML and CSV; JSON (CelesTrak's list of records) is the same fields as plain values,
    # which its `initialize` reads as they are
    with path.open("rb" if suffix == ".xml" else "r") as f:
        fields = json.load(f) if suffix == ".json" else list(sgp4_omm.parse_xml(f) if suffix == ".xml" else
                                                               sgp4_omm.parse_csv(f))
    assert len(fields) == len(tles)
    for fields_i, sat in zip(fields, back.satrecs):
        reference = Satrec()
        sgp4_omm.initialize(reference, fields_i, WGS72)
        np.testing.assert_allclose(sat.sgp4_tsince(500.0)[1], reference.sgp4_tsince(500.0)[1], atol=1e-6)


def test_omm_missing_keyword_is_named(tmp_path):
    row = hs.tle_to_omm(hs.parse_tle(*IRIDIUM_PLAIN))
    del row["BSTAR"]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps([row]))
    with pytest.raises(hs.TLEError, match="bad.json, entry 1: missing OMM keyword"):
        hs.load(path)


def test_batched_common_epoch_matches_per_satellite_and_errors_are_surfaced():
    cases, _ = _verification_set()
    sats = hs.load([hs.parse_tle(l1, l2, verify_checksum=False) for l1, l2, _ in cases])
    minutes = np.linspace(0.0, 300.0, 7)
    r, v = hs.propagate(sats[:6], minutes, since="2006-06-25T00:00:00Z")
    jd = hj.time.parse_epoch("2006-06-25T00:00:00Z")
    for i, sat in enumerate(sats[:6].satrecs):
        _, r_i, v_i = sat.sgp4_array(np.full(7, jd[0]), jd[1] + minutes / 1440.0)
        np.testing.assert_allclose(r[i], r_i, rtol=0, atol=1e-9)
    with pytest.raises(hs.SGP4Error, match=r"satellite 28872: error 6, the satellite has decayed"):
        hs.propagate(sats, [0.0, 60.0])
    r, v = hs.propagate(sats, [0.0, 60.0], on_error="nan")
    _, _, codes = hs.propagate_with_codes(sats, [0.0, 60.0])
    assert np.isnan(r[codes != 0]).all() and np.isfinite(r[codes == 0]).all()
    assert r.shape == (33, 2, 3)


def test_teme_frames_vallado_example_3_15():
    """Vallado 2013 Ex. 3-15, 2004-04-06 07:51:28.386009 UTC: TEME -> GCRF and ITRF (with its EOP)."""
    jd = hj.time.parse_epoch("2004-04-06T07:51:28.386009Z")
    r, v = np.array([5094.18016210, 6127.64465950, 6380.34453270]), np.array([-4.746131487, 0.785818041, 5.531931288])
    rg, vg = hs.teme_to_gcrf(r, v, *jd)
    np.testing.assert_allclose(rg, [5102.50895790, 6123.01140070, 6378.13692820], rtol=0, atol=ONE_CM)
    np.testing.assert_allclose(vg, [-4.7432201570, 0.7905364970, 5.5337557270], rtol=0, atol=1e-8)
    ri, vi = hs.teme_to_itrf(r, v, *jd, dut1_s=-0.4399619, xp_arcsec=-0.140682, yp_arcsec=0.333309)
    np.testing.assert_allclose(ri, [-1033.4793830, 7901.2952754, 6380.3565958], rtol=0, atol=ONE_CM)
    np.testing.assert_allclose(vi, [-3.225636520, -2.872451450, 5.531924446], rtol=0, atol=1e-7)  # LOD left out
    # many times: the interpolated rotation equals the exact one
    t = np.linspace(0.0, 20.0, 5000)
    many = hs.teme_to_gcrf(np.broadcast_to(r, (5000, 3)), np.broadcast_to(v, (5000, 3)), np.full(5000, jd[0]), jd[1] + t)[0]
    exact = np.stack([hs.teme_to_gcrf(r, v, jd[0], jd[1] + ti)[0] for ti in t[::500]])
    np.testing.assert_allclose(many[::500], exact, rtol=0, atol=1e-6)  # a millimetre


def test_states_hand_over_to_the_core_and_osculating_elements():
    sats = hs.load(*IRIDIUM_PLAIN)
    minutes = np.linspace(0.0, 100.0, 11)
    x = hs.states(sats, minutes, frame="gcrf")
    assert x.shape == (1, 11, 6)
    # a J2 flight from the SGP4 state (GCRF) stays within a few km of SGP4 over 10 minutes
    traj = hj.propagate(x[0, 0], np.array([0.0, 600.0]), hj.ForceModel(gravity="J2"))
    x10 = hs.states(sats, [10.0], frame="gcrf")[0, 0]
    assert np.linalg.norm(np.asarray(traj)[-1, :3] - x10[:3]) < 2.0
    coe = hs.osculating_elements(sats, minutes)
    assert np.all(np.abs(np.degrees(coe[0, :, 2]) - 86.45) < 0.1) and np.all(coe[0, :, 1] < 3e-3)
    a_mean = (398600.8 / (sats.tles[0].mean_motion_rev_day * 2 * np.pi / 86400) ** 2) ** (1 / 3)  # 7126 km
    assert np.all(np.abs(coe[0, :, 0] - a_mean) < 15.0)  # J2 short-period terms: about 9 km here
    # ground track from GCRF (the core's model) agrees with SGP4's own TEME -> ITRF within the core's 25"
    epoch = tuple(float(p[0]) for p in sats.epochs_jd())
    lat, lon, _ = hj.geodetic(x[0], epoch, minutes * 60.0)
    itrf = hs.states(sats, minutes, frame="itrf")[0]
    lat_i, lon_i, _ = hj.frames.itrf_to_geodetic(itrf[:, :3])
    np.testing.assert_allclose(np.asarray(lat), np.degrees(lat_i), atol=0.01)
    np.testing.assert_allclose(np.asarray(lon), np.degrees(lon_i), atol=0.01)


def test_vallados_own_file_loads_notes_after_column_69_ignored():
    """SGP4-VER.TLE carries start/stop/step after column 69 of line 2; the line 1s of its three error-code
    cases (satellites 33333-33335, lines 100-106) have checksums that do not match."""
    path = files("sgp4") / "SGP4-VER.TLE"
    cases, _ = _verification_set()
    with pytest.warns(UserWarning, match="ignored notes after column 69 in 33 element set"):
        sats = hs.load(str(path), verify_checksum=False)
    assert [t.satnum for t in sats.tles] == [Satrec.twoline2rv(l1, l2).satnum for l1, l2, _ in cases]
    assert all(len(t.lines[1]) == 69 for t in sats.tles)
    # the notes themselves are kept: Vallado's start, stop and step times of each case
    assert [[float(x) for x in t.trailing[1].split()] for t in sats.tles] == [times for _, _, times in cases]
    assert all(t.trailing[0] == "" for t in sats.tles)
    with pytest.warns(UserWarning) as caught:
        checked = hs.load(str(path), on_error="skip")
    messages = [str(w.message) for w in caught]
    assert any("skipped 3 bad entries" in m for m in messages), messages
    assert any("ignored notes after column 69 in 30 element set" in m for m in messages), messages
    assert len(checked.tles) == 30
    assert [e.lineno for e in checked.rejected] == [100, 103, 106]
    assert all("checksum" in e.reason for e in checked.rejected)
    # strict=True refuses the notes, naming the line in the file
    with pytest.raises(hs.TLEError, match=r"line 2 carries '0\.00 +4320\.0 +360\.00' after column 69") as err:
        hs.load(str(path), verify_checksum=False, strict=True)
    assert err.value.lineno == 4


def test_the_shipped_sample_tle_file_is_read_and_holds_the_papers_iridium_162():
    from homa_jax.cases import get_case

    sats = hs.load(hs.SAMPLE_TLE)
    assert [t.name for t in sats.tles] == ["IRIDIUM 162", "VANGUARD 1", "SGP4-VER 04632", "SGP4-VER 28626 GEO"]
    assert sats.find("IRIDIUM 162").tles[0].lines == tuple(get_case("iridium-162").tle)
