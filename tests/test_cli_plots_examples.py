import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import homa_jax as hj
from homa_jax import cli, plot
from homa_jax.plot.figures import split_at_dateline, coastlines

ROOT = Path(__file__).resolve().parents[1]


def test_homa_help(capsys):
    assert cli.main([]) == 0
    assert "orbit" in capsys.readouterr().out


def test_homa_orbit_default_is_homa_sec5_1(tmp_path, capsys):
    assert cli.main(["orbit", "--out", str(tmp_path), "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "homa-sec5.1" in text and "16485.5" in text
    info = json.loads((tmp_path / "orbit.json").read_text())
    np.testing.assert_allclose(info["state_km_km_s"][:3], [-3592.04, -20371.47, 0.0], atol=0.01)
    oem = hj.ccsds.read_oem(tmp_path / "orbit.oem")  # one revolution, 721 samples, from the state printed
    assert oem.states.shape == (721, 6) and oem.t_s[-1] == pytest.approx(16485.535, abs=1e-3)
    np.testing.assert_allclose(oem.states[0], info["state_km_km_s"], rtol=1e-15)
    assert cli.main(["orbit", "--out", str(tmp_path / "xml"), "--no-figures", "--oem-format", "xml"]) == 0
    xml = tmp_path / "xml" / "orbit.oem.xml"
    assert xml.read_text().lstrip().startswith("<?xml") and "orbit.oem.xml" in capsys.readouterr().out
    np.testing.assert_array_equal(hj.ccsds.read_oem(xml).states, oem.states)


def _movie_frames(path: Path) -> np.ndarray:
    """Every frame (F, H, W, 3) of a GIF (pillow) or of an MP4 (decoded by ffmpeg)."""
    if path.suffix == ".gif":
        from PIL import Image, ImageSequence

        return np.stack([np.asarray(f.convert("RGB"), int) for f in ImageSequence.Iterator(Image.open(path))])
    size = subprocess.run(["ffprobe", "-v", "error", "-select_streams", "v:0", "-show_entries", "stream=width,height",
                           "-of", "csv=p=0", str(path)], capture_output=True, text=True, check=True).stdout
    w, h = (int(n) for n in size.strip().split(","))
    raw = subprocess.run(["ffmpeg", "-v", "error", "-i", str(path), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
                         capture_output=True, check=True).stdout
    return np.frombuffer(raw, np.uint8).reshape(-1, h, w, 3).astype(int)


def _assert_moves(frames: np.ndarray, name: str):
    # 120 frames, and the satellite (with its trail and the turning Earth) has moved by the middle one
    assert len(frames) == 120, name
    assert np.sum(np.any(np.abs(frames[60] - frames[0]) > 40, axis=-1)) > 50, name


def test_homa_orbit_writes_figures_and_animations_as_mp4_with_ffmpeg_and_gif_without(tmp_path, monkeypatch):
    from homa_jax.plot.animation import write_animations
    from homa_jax.plot.viewer import Track

    assert cli.main(["orbit", "--case", "molniya", "--out", str(tmp_path), "--points", "200", "--animate"]) == 0
    for name in ("orbit_3d", "ground_track", "state_history", "element_history", "anomalies"):
        f = tmp_path / f"{name}.png"
        assert f.exists() and f.stat().st_size > 10_000, name
    report = (tmp_path / "report.html").read_text()
    assert 'id="fig-scene"' in report and 'id="fig-ground"' in report and "molniya" in report
    suffix = ".mp4" if shutil.which("ffmpeg") else ".gif"
    for name in ("animation_3d", "animation_ground_track"):
        _assert_moves(_movie_frames(tmp_path / f"{name}{suffix}"), name)
    if suffix == ".mp4":  # and the same orbit on a machine without ffmpeg
        oem = hj.ccsds.read_oem(tmp_path / "orbit.oem")
        monkeypatch.setenv("PATH", "")
        gifs = write_animations(tmp_path / "gif", [Track("molniya", oem.t_s, oem.states)], hj.EARTH, oem.epoch)
        assert [g.suffix for g in gifs] == [".gif", ".gif"]
        for g in gifs:
            _assert_moves(_movie_frames(g), g.name)


def test_homa_orbit_from_state_and_elements(tmp_path, capsys):
    assert cli.main(["orbit", "--state", "7000", "0", "0", "0", "7.5", "1", "--out", str(tmp_path), "--no-figures"]) == 0
    assert "classical" in capsys.readouterr().out
    assert cli.main(["orbit", "--coe", "3000", "0.1", "10", "0", "0", "0", "--central", "moon", "--out",
                     str(tmp_path), "--no-figures"]) == 0
    assert "moon" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["orbit", "--coe", "7000", "1.5", "0", "0", "0", "0"], "hyperbola"),
    (["orbit", "--case", "nope"], "known cases"),
    (["orbit", "--central", "vulcan"], "unknown body"),
    (["orbit", "--epoch", "2024-02-30T00:00:00Z"], "day is out of range"),
    (["orbit", "--duration", "-5"], "positive"),
    (["orbit", "--coe", "3000", "0", "51.6", "30", "40", "0"], "the position is inside the earth"),
    (["orbit", "--coe", "7000", "0.01", "200", "0", "0", "0"], "inclination must be in [0, 180] deg"),
    (["orbit", "--state", "7000", "0", "0", "0", "0", "0"], "no angular momentum"),
    (["orbit", "--state", "7000", "0", "0", "1", "0", "0"], "no angular momentum"),
])
def test_homa_orbit_bad_input_is_named(argv, message, capsys, tmp_path):
    assert cli.main(argv + ["--out", str(tmp_path), "--no-figures"]) == 2
    assert message in capsys.readouterr().err


def test_homa_orbit_warns_of_a_perigee_below_the_surface(capsys, tmp_path):
    assert cli.main(["orbit", "--coe", "7000", "0.1", "51.6", "0", "0", "90", "--out", str(tmp_path),
                     "--no-figures"]) == 0
    assert "warning: the perigee radius 6300.0 km is below the earth's surface" in capsys.readouterr().err


def test_homa_orbit_of_a_tle_says_which_elements_are_mean_and_which_osculating(capsys, tmp_path):
    assert cli.main(["orbit", "--case", "iridium-162", "--out", str(tmp_path), "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert "TLE mean elements (SGP4 theory, TEME): i = 86.4" in out and "osculating state and elements in GCRF" in out


def test_console_script_runs():
    r = subprocess.run([sys.executable, "-m", "homa_jax.cli", "orbit", "--list-cases"], capture_output=True, text=True)
    assert r.returncode == 0 and "geo-teardrop" in r.stdout


def test_coastlines_are_shipped_and_plausible():
    lon, lat = coastlines()
    ok = np.isfinite(lon)
    assert ok.sum() > 4000
    assert np.all(np.abs(lon[ok]) <= 180) and np.all(np.abs(lat[ok]) <= 90)


def test_ground_track_is_broken_at_the_date_line():
    lon = np.array([170.0, 179.0, -179.0, -170.0])
    lat = np.array([0.0, 1.0, 2.0, 3.0])
    lo, la = split_at_dateline(lon, lat)
    assert np.isnan(lo[2]) and lo.size == 5 and la[3] == 2.0


def test_figures_save_png(tmp_path):
    ts = np.linspace(0, 6000, 50)
    traj = np.asarray(hj.kepler(hj.coe_to_rv(np.array([7000.0, 0.01, 0.9, 0.0, 0.0, 0.0]), hj.EARTH.mu), ts,
                                hj.EARTH.mu))
    fig = plot.plot_orbit_3d(traj, path=tmp_path / "a")
    assert (tmp_path / "a.png").exists() and fig is not None


def test_user_catalogue_saves_and_finds_orbits(tmp_path, monkeypatch, capsys):
    from homa_jax.cases import Case, get_case, save_case

    monkeypatch.setenv("HOMA_JAX_ORBITS", str(tmp_path / "orbits.json"))
    save_case(Case("My LEO", (7000.0, 0.001, 45.0, 10.0, 20.0, 30.0), "a test orbit"))
    leo = get_case("my leo")
    np.testing.assert_allclose(leo.coe()[2], np.radians(45.0))
    with pytest.raises(ValueError, match="already has"):
        save_case(Case("my leo", (8000.0, 0.0, 0.0, 0.0, 0.0, 0.0), "again"))
    with pytest.raises(ValueError, match="built-in"):
        save_case(Case("ISS", (8000.0, 0.0, 0.0, 0.0, 0.0, 0.0), "shadow"))
    # from the command line: a TLE file, saved under a name, then used by name
    tle = get_case("iridium-162").tle
    (tmp_path / "iridium.tle").write_text(f"IRIDIUM 162\n{tle[0]}\n{tle[1]}\n")
    assert cli.main(["orbit", "--tle", str(tmp_path / "iridium.tle"), "--satellite", "43482", "--save-as", "iri",
                     "--out", str(tmp_path), "--no-figures"]) == 0
    assert "43482 IRIDIUM 162 (SGP4)" in capsys.readouterr().out
    assert cli.main(["orbit", "--list-cases"]) == 0
    listing = capsys.readouterr().out
    assert "my leo" in listing and "iri " in listing
    assert cli.main(["orbit", "--case", "iri", "--out", str(tmp_path), "--no-figures"]) == 0
    info = json.loads((tmp_path / "orbit.json").read_text())
    np.testing.assert_allclose(info["state_km_km_s"], get_case("iridium-162").state(), atol=1e-9)
    assert cli.main(["orbit", "--tle", str(tmp_path / "iridium.tle"), "--satellite", "nope", "--out",
                     str(tmp_path), "--no-figures"]) == 2
    assert "no satellite named or numbered 'nope'" in capsys.readouterr().err
    (tmp_path / "orbits.json").write_text('{"cases": [{"name": "x", "description": "bad", "coe_deg": [1, 2]}]}')
    with pytest.raises(ValueError, match="entry 1"):
        get_case("x")


def _text_boxes(fig, texts):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    return [t.get_window_extent(renderer) for t in texts]


def _overlapping(boxes):
    return [(i, j) for i in range(len(boxes)) for j in range(i) if boxes[i].overlaps(boxes[j])]


def test_figures_name_their_frame_pair_colours_and_keep_labels_and_legends_apart():
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(3)
    # eight impulses, four of them within a few hundred km of one another (as Table 1's first burns)
    burns = np.concatenate([7000.0 + rng.normal(0, 200.0, (4, 3)), rng.uniform(-40000, 40000, (4, 3))])
    orbit = np.stack([42000 * np.cos(np.linspace(0, 6.3, 200)), 42000 * np.sin(np.linspace(0, 6.3, 200)),
                      np.zeros(200)], axis=-1)
    fig = plot.plot_orbit_3d([orbit], labels=["target"], points=burns, point_labels=[str(k) for k in range(1, 9)],
                             points_label="impulses")
    ax = fig.axes[0]
    assert "GCRF" in ax.get_title() and ax.get_xlabel() == "x GCRF (km)"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["target", "impulses"]
    labels = [t for t in ax.texts if t.get_text() in set("12345678")]
    assert len(labels) == 8 and not _overlapping(_text_boxes(fig, labels))
    plt.close(fig)

    lat = [np.linspace(-50, 50, 100), np.zeros(100)]
    lon = [np.linspace(-100, 100, 100), np.linspace(-30, 30, 100)]
    markers = [[0.0, -80.0], [0.5, -79.0], [-0.5, -78.5], [1.0, -81.0], [20.0, 40.0]]
    fig = plot.plot_ground_track(lat, lon, labels=["chaser", "target"], markers=markers,
                                 marker_sizes=[1.0, 0.5, 0.8, 0.1, 0.3], marker_labels=list("12345"))
    ax = fig.axes[0]
    legend = ax.get_legend()
    assert [t.get_text() for t in legend.get_texts()] == ["chaser", "target", "impulses (area ~ |dv|)"]
    labels = [t for t in ax.texts if t.get_text() in set("12345")]
    boxes = _text_boxes(fig, labels)
    assert len(labels) == 5 and not _overlapping(boxes)
    assert legend.get_window_extent().y1 < ax.get_window_extent().y0  # below the map, not over it
    assert "ITRF" in ax.get_xlabel()
    plt.close(fig)

    ts = np.linspace(0.0, 3600.0, 50)
    chaser, target = rng.normal(size=(2, 50, 6))
    fig = plot.plot_state_history(ts, [chaser, target], labels=("chaser", "target"), title="States")
    top = fig.axes[0]
    lines = {line.get_label(): line for line in top.get_lines()}
    for c in "xyz":  # a component of both spacecraft: one colour, solid against dashed
        assert lines[f"{c} chaser"].get_color() == lines[f"{c} target"].get_color()
        assert (lines[f"{c} chaser"].get_linestyle(), lines[f"{c} target"].get_linestyle()) == ("-", "--")
    assert top.get_title() == "States (GCRF)"
    assert top.get_legend().get_window_extent().x0 > top.get_window_extent().x1  # beside the axes
    plt.close(fig)
    fig = plot.plot_state_history(ts, chaser)  # one trajectory: components only, no "x chaser"
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["x", "y", "z"]
    plt.close(fig)
