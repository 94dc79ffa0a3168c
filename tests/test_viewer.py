"""report.html: written by `homa view` from a plan.json, opened in headless Chromium, looked at pixel by pixel."""
import json
import re
import shutil
import subprocess

import numpy as np
import pytest

import homa_jax as hj
from homa_jax import cli

MU = hj.EARTH.mu
WINDOW = (1600, 1400)


def _lambert_plan(folder):
    """A two-impulse plan: coast 1,000 s, then a 4,000 s Lambert arc to the target; plan.json as write_plan has it."""
    chaser0 = np.asarray(hj.coe_to_rv(np.array([7000.0, 0.001, np.radians(51.6), 0.3, 0.0, 0.0]), MU))
    target0 = np.asarray(hj.coe_to_rv(np.array([8000.0, 0.01, np.radians(50.0), 0.35, 0.2, 0.4]), MU))
    t1, t2 = 1000.0, 5000.0
    c1 = np.asarray(hj.kepler(chaser0, t1, MU))
    g2 = np.asarray(hj.kepler(target0, t2, MU))
    v1, v2 = (np.asarray(v) for v in hj.lambert(c1[:3], g2[:3], t2 - t1, MU))
    dv = [v1 - c1[3:], g2[3:] - v2]
    plan = {"version": hj.__version__, "epoch": "2024-03-01T00:00:00Z", "frame": "GCRF", "mu_km3_s2": MU,
            "dynamics": {"model": "two-body", "central": "earth", "mu_km3_s2": MU}, "scenario": "lambert test",
            "chaser_state0": list(chaser0), "target_state0": list(target0),
            "impulses": [{"t_s": t, "dv_km_s": list(d)} for t, d in zip((t1, t2), dv)],
            "impulse_limit_km_s": 5.0, "horizon_s": 6000.0, "r_min_km": 6578.0,
            "total_dv_km_s": float(sum(np.linalg.norm(d) for d in dv))}
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "plan.json").write_text(json.dumps(plan))
    return plan


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("view")
    _lambert_plan(folder)
    assert cli.main(["view", str(folder)]) == 0
    return folder / "report.html"


def test_homa_view_flies_the_plan_again(report, capsys):
    assert cli.main(["view", str(report.parent / "plan.json")]) == 0
    out = capsys.readouterr().out
    assert "lambert test: total dv 0.8911 km/s" in out and ", feasible when flown again" in out


def test_homa_view_writes_a_self_contained_report(report, capsys):
    text = report.read_text()
    assert report.stat().st_size < 10e6
    assert not re.search(r"<script[^>]+src=|<link[^>]+href=", text)  # nothing to fetch: plotly.js is inside
    assert re.search(r'<tbody><tr data-t="1000.0">', text)  # the impulse table, linked to the slider
    data = json.loads(re.search(r'id="homa-data">(.*?)</script>', text, re.S).group(1).replace("<\\/", "</"))
    assert len(data["t"]) == 600 and data["t"][0] == 0.0 and data["t"][-1] == 5000.0
    assert len(data["itrf_to_gcrf"]) == 9 * 600  # the Earth turns: one matrix a frame


@pytest.mark.parametrize("change, message", [
    (lambda p: p.pop("impulses"), "no 'impulses'"),
    (lambda p: p.update(version="99.0.0"), "newer than this homa_jax"),
    (lambda p: p.update(mu_km3_s2=1.0), "no known central body"),
])
def test_homa_view_names_what_is_wrong_with_a_plan(tmp_path, capsys, change, message):
    plan = _lambert_plan(tmp_path)
    change(plan)
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    assert cli.main(["view", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err


def test_homa_view_of_a_folder_without_a_result(tmp_path, capsys):
    assert cli.main(["view", str(tmp_path)]) == 2
    assert "neither plan.json" in capsys.readouterr().err


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    pytest.fail("headless Chromium is needed to look at report.html; install Debian's chromium package "
                "(.ci/run does)")


def _open(report, fragments, folder):
    """Open report.html#fragment for each fragment in headless Chromium (software WebGL), all at once; the
    screenshots and the page's <body> tag (its status) of each."""
    runs = [subprocess.Popen([_chromium(), "--headless", "--no-sandbox", "--enable-unsafe-swiftshader",
                              "--use-angle=swiftshader", "--hide-scrollbars", f"--window-size={WINDOW[0]},{WINDOW[1]}",
                              "--virtual-time-budget=6000", f"--screenshot={folder / f'{k}.png'}", "--dump-dom",
                              f"--user-data-dir={folder / f'profile{k}'}", f"{report.resolve().as_uri()}#{fragment}"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for k, fragment in enumerate(fragments)]
    from PIL import Image

    out = []
    for k, run in enumerate(runs):
        stdout, stderr = run.communicate(timeout=180)
        body = re.search(r"<body[^>]*>", stdout)
        assert body, stderr[-2000:]
        out.append((np.asarray(Image.open(folder / f"{k}.png").convert("RGB")).astype(int), body.group(0)))
    return out


def test_report_draws_the_scene_and_the_slider_moves_the_spacecraft(report, tmp_path):
    (start, body0), (later, body1) = _open(report, ["t=0", "t=0.5"], tmp_path)
    for body, frame in ((body0, 0), (body1, 300)):
        assert 'data-status="ready"' in body, body  # no error in the console, every plot drawn
        assert f'data-frame="{frame}"' in body
    assert start.shape == (WINDOW[1], WINDOW[0], 3)
    background = np.array([0x0D, 0x13, 0x21])
    scene = start[100:720, 0:880]  # the 3D panel: top left
    drawn = np.any(np.abs(scene - background) > 30, axis=-1)
    assert drawn.mean() > 0.05  # the Earth, its coastlines and the orbits are there
    earth_blue = (scene[..., 2] > scene[..., 0] + 40) & (scene[..., 2] > 120)
    assert earth_blue.sum() > 2000
    track = (scene[..., 0] > 200) & (scene[..., 1] > 150) & (scene[..., 2] < 140)  # the chaser's yellow-orange path
    assert track.sum() > 200
    moved = np.any(np.abs(later - start) > 40, axis=-1)
    assert moved[100:720, 0:880].sum() > 100  # in the 3D view: the spacecraft and the turning Earth
    assert moved[100:720, 890:].sum() > 20  # on the ground track: the markers


def test_plan_ephemerides_in_ccsds_xml_hold_the_same_states(report):
    from homa_jax.optimize.report import read_plan, write_ephemerides

    result = read_plan(report.parent / "plan.json")
    xml = write_ephemerides(result, report.parent / "xml", oem_format="xml")
    kvn = write_ephemerides(result, report.parent / "kvn")
    assert [p.name for p in xml] == ["chaser.oem.xml", "target.oem.xml", "maneuvers.opm"]
    for a, b in zip(xml[:2], kvn[:2]):
        assert a.read_text().lstrip().startswith("<?xml")
        np.testing.assert_array_equal(hj.ccsds.read_oem(a).states, hj.ccsds.read_oem(b).states)
    with pytest.raises(ValueError, match="oem_format must be one of"):
        write_ephemerides(result, report.parent / "bad", oem_format="json")


def test_a_removed_burn_is_said_so_and_is_no_maneuver(tmp_path):
    # the Lambert plan with a third, zero burn half way along its arc: a plan of two burns flown
    from homa_jax.optimize.report import format_table, read_plan, write_ephemerides, write_plan, write_report

    plan = _lambert_plan(tmp_path)
    first, last = plan["impulses"]
    plan["impulses"] = [first, {"t_s": 3000.0, "dv_km_s": [0.0, 0.0, 0.0]}, last]
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    result = read_plan(tmp_path / "plan.json")
    assert result.feasible and list(result.flown) == [True, False, True]
    table = format_table(result).splitlines()
    assert table[2].startswith("      2      3000.0") and table[2].endswith(" removed")
    assert table[-1] == "2 of 3 burns flown (removed, not needed: 2)"
    write_plan(result, tmp_path / "out")
    assert [i["removed"] for i in json.loads((tmp_path / "out" / "plan.json").read_text())["impulses"]] == \
        [False, True, False]
    opm = write_ephemerides(result, tmp_path / "out")[-1].read_text()
    assert opm.count("MAN_EPOCH_IGNITION") == 2 and "COMMENT impulse 1," in opm and "COMMENT impulse 3," in opm
    report = write_report(result, tmp_path / "out").read_text()
    assert "2 of 3 burns flown" in report and '<tr data-t="3000.0"><td>2</td><td>3000.0</td><td>removed</td>' in report
