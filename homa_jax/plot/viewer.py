"""report.html: one self-contained page (plotly.js inside, no network) to turn an orbit or a rendezvous
around in 3D, scrub through time, and read the ground track, histories and impulse table beside it.

The 3D scene is inertial (GCRF); the Earth's coastlines and graticule turn with it by the same rotation
that the ground tracks use (`frames.gcrf_to_itrf_matrix`), one matrix per animation frame.
"""
from __future__ import annotations

import html
import json
from pathlib import Path
from typing import NamedTuple, Sequence

import numpy as np

from ..constants import EARTH, Body
from .figures import body_fixed_xyz, coastlines, continuous_deg, sphere_grid, split_at_dateline, unwrap_breaks

FRAMES = 600  # animation frames over the whole span
PATH_POINTS = 2500  # most samples drawn per trajectory
ARC_COLOURS = ("#ff9f1c", "#2ec4b6", "#e71d36", "#9b5de5", "#f15bb5", "#fee440", "#00bbf9", "#00f5d4")
TRACK_COLOURS = ("#ffd166", "#8ecae6", "#b5e48c", "#ffadad")
BACKGROUND = "#0d1321"


class Track(NamedTuple):
    """A trajectory to show: name, times (M,) s from the epoch, states (M, 6) GCRF km and km/s; `breaks`
    (times of burns) split its path into coasts drawn in their own colours."""
    name: str
    t: np.ndarray
    states: np.ndarray
    breaks: tuple = ()


class Burn(NamedTuple):
    """An impulse: time (s), position (3,) km, dv (3,) km/s inertial, and a hover text."""
    t: float
    r: np.ndarray
    dv: np.ndarray
    text: str


def thin_samples(t, x, n=PATH_POINTS):
    """At most n samples of a path, first and last kept."""
    if len(t) <= n:
        return t, x
    idx = np.unique(np.linspace(0, len(t) - 1, n).round().astype(int))
    return t[idx], x[idx]


def _nan_list(a) -> list:
    """A JSON-ready list: NaN breaks lines in plotly, and JSON has no NaN, so they become null."""
    return [None if not np.isfinite(v) else round(float(v), 6) for v in np.asarray(a, float).ravel()]


def positions_at(track: Track, ts) -> np.ndarray:
    """(len(ts), 3) positions of a track at times ts, linear between its samples."""
    return np.stack([np.interp(ts, track.t, track.states[:, i]) for i in range(3)], 1)


def itrf_to_gcrf_matrices(epoch: str, ts) -> np.ndarray:
    """(len(ts), 3, 3) rotations ITRF -> GCRF at ts: the ground tracks' frame model, turned around."""
    from ..compiled import compiled_call
    from ..frames import gcrf_to_itrf_matrix
    from ..time import parse_epoch

    return np.swapaxes(np.asarray(compiled_call(gcrf_to_itrf_matrix, parse_epoch(epoch), np.asarray(ts))), -1, -2)


def _earth_fixed_lines(radius):
    """Coastlines and a 30-degree graticule as Earth-fixed points (NaN-separated), just above the surface."""
    clon, clat = coastlines()
    lines = []
    for lat0 in range(-60, 61, 30):
        lines += [np.stack([np.linspace(-180, 180, 121), np.full(121, lat0)], 1), [[np.nan, np.nan]]]
    for lon0 in range(-180, 180, 30):
        lines += [np.stack([np.full(61, lon0), np.linspace(-90, 90, 61)], 1), [[np.nan, np.nan]]]
    grid = np.concatenate(lines)
    return body_fixed_xyz(clon, clat, 1.004 * radius), body_fixed_xyz(grid[:, 0], grid[:, 1], 1.004 * radius)


def write_report_html(path: str | Path, *, title: str, epoch: str, central: Body, tracks: Sequence[Track],
                      burns: Sequence[Burn] = (), orbits: Sequence[tuple] = (), table_rows: Sequence[dict] = (),
                      summary: str = "") -> Path:
    """Write the interactive report.

    Args:
        path: the .html file to write.
        title: the page's heading.
        epoch: UTC epoch of the times.
        central: the central body.
        tracks: the moving objects, the first one leading (its elements are plotted; the camera can follow it).
        burns: impulses drawn as arrows scaled by |dv| with a hover readout, and marked on the ground track.
        orbits: (name, states (M, 6)) reference orbits drawn as thin lines (initial and final orbits).
        table_rows: rows of the impulse table: dicts of column -> text, with a "t_s" key for linking.
        summary: a line of text under the heading.
    """
    import plotly
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    from ..elements import rv_to_coe
    from ..frames import geodetic

    if not tracks:
        raise ValueError("tracks must hold at least one trajectory")
    t0 = min(float(tr.t[0]) for tr in tracks)
    t1 = max(float(tr.t[-1]) for tr in tracks)
    frames_t = np.linspace(t0, t1, FRAMES)
    earth = central.name == EARTH.name
    extent = max(central.radius * 1.3, *(np.nanmax(np.abs(tr.states[:, :3])) for tr in tracks)) * 1.05

    # --- 3D scene ---
    scene = go.Figure()
    sx, sy, sz = sphere_grid(central.radius, 48, 24)
    scene.add_trace(go.Surface(x=sx, y=sy, z=sz, colorscale=[[0, "#1d4e89"], [1, "#2a6fb0"]], showscale=False,
                               hoverinfo="skip", name=central.name, lighting=dict(ambient=0.7, diffuse=0.5)))
    rotating = {}
    if earth:
        coast, grid = _earth_fixed_lines(central.radius)
        for name, pts, colour, width in (("coastlines", coast, "#e6eef7", 2), ("graticule", grid, "#6c8ebf", 1)):
            rotating[name] = {"index": len(scene.data), "xyz": [_nan_list(pts[:, i]) for i in range(3)]}
            scene.add_trace(go.Scatter3d(x=pts[:, 0], y=pts[:, 1], z=pts[:, 2], mode="lines", hoverinfo="skip",
                                         line=dict(color=colour, width=width), name=name, showlegend=False))
    for k, (name, x) in enumerate(orbits):
        scene.add_trace(go.Scatter3d(x=x[:, 0], y=x[:, 1], z=x[:, 2], mode="lines", name=name, hoverinfo="name",
                                     line=dict(color=("#8d99ae", "#adb5bd")[k % 2], width=2, dash="dot")))
    for k, tr in enumerate(tracks):
        edges = [t0, *tr.breaks, t1 + 1.0]
        path_t, path_x = thin_samples(tr.t, tr.states)
        for j, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
            m = (path_t >= a) & (path_t <= b)
            if m.sum() < 2:
                continue
            t, x = path_t[m], path_x[m]
            colour = ARC_COLOURS[j % len(ARC_COLOURS)] if tr.breaks else TRACK_COLOURS[k % len(TRACK_COLOURS)]
            label = f"{tr.name} coast {j}" if tr.breaks else tr.name
            scene.add_trace(go.Scatter3d(x=x[:, 0], y=x[:, 1], z=x[:, 2], mode="lines", legendgroup=tr.name,
                                         name=f"{tr.name} (a colour per coast)" if tr.breaks else tr.name,
                                         showlegend=j == 0,
                                         line=dict(color=colour, width=4 if k == 0 else 3),
                                         hovertemplate=f"{label}<br>t = %{{customdata:.1f}} s<extra></extra>",
                                         customdata=t))
    if burns:
        dvs = np.array([np.linalg.norm(b.dv) for b in burns])
        scale = 0.12 * extent / max(dvs.max(), 1e-9)  # the largest impulse is an eighth of the scene
        tips = np.array([b.r + b.dv * scale for b in burns])
        shaft = np.concatenate([[b.r, tip, [np.nan] * 3] for b, tip in zip(burns, tips)])
        scene.add_trace(go.Scatter3d(x=shaft[:, 0], y=shaft[:, 1], z=shaft[:, 2], mode="lines", hoverinfo="skip",
                                     line=dict(color="#ff4d6d", width=6), name="impulses (scaled by |dv|)"))
        head = 0.035 * extent * np.array([b.dv for b in burns]) / np.maximum(dvs, 1e-12)[:, None]
        scene.add_trace(go.Cone(x=tips[:, 0], y=tips[:, 1], z=tips[:, 2], u=head[:, 0], v=head[:, 1], w=head[:, 2],
                                anchor="tip", sizemode="raw", sizeref=1.0, showscale=False,
                                colorscale=[[0, "#ff4d6d"], [1, "#ff4d6d"]], hoverinfo="skip", name="arrow heads"))
        pts = np.array([b.r for b in burns])
        scene.add_trace(go.Scatter3d(x=pts[:, 0], y=pts[:, 1], z=pts[:, 2], mode="markers+text", name="burns",
                                     text=[str(k + 1) for k in range(len(burns))], textfont=dict(color="#ffccd5"),
                                     marker=dict(size=5, color="#ff4d6d"), hovertext=[b.text for b in burns],
                                     hoverinfo="text"))
    movers = []
    positions = []
    for k, tr in enumerate(tracks):
        pos = positions_at(tr, frames_t)
        positions.append(pos)
        movers.append(len(scene.data))
        scene.add_trace(go.Scatter3d(x=pos[:1, 0], y=pos[:1, 1], z=pos[:1, 2], mode="markers", name=f"{tr.name} now",
                                     marker=dict(size=7 if k == 0 else 6, color=TRACK_COLOURS[k % len(TRACK_COLOURS)],
                                                 symbol="diamond" if k == 0 else "circle",
                                                 line=dict(color="white", width=1))))
    axis = dict(range=[-extent, extent], showbackground=False, color="#8d99ae", gridcolor="#253044",
                zerolinecolor="#253044", title=dict(font=dict(size=11)))
    scene.update_layout(
        paper_bgcolor=BACKGROUND, font=dict(color="#e0e6ef", size=12), margin=dict(l=0, r=0, t=30, b=0),
        title=dict(text=f"GCRF, km; the {central.name.capitalize()} turns with time", x=0.01, font=dict(size=13)),
        legend=dict(x=0.0, y=0.0, yanchor="bottom", bgcolor="rgba(13,19,33,0.6)", font=dict(size=11)),
        scene=dict(xaxis={**axis, "title": {"text": "x (km)"}}, yaxis={**axis, "title": {"text": "y (km)"}},
                   zaxis={**axis, "title": {"text": "z (km)"}}, aspectmode="cube",
                   camera=dict(eye=dict(x=0.85, y=0.85, z=0.5))),
        uirevision="keep")

    # --- ground track, element and state histories ---
    hours = frames_t / 3600.0
    figs = {"scene": scene}
    ground = None
    if earth:
        ground = go.Figure()
        clon, clat = coastlines()
        ground.add_trace(go.Scatter(x=clon, y=clat, mode="lines", line=dict(color="#5c677d", width=1),
                                    hoverinfo="skip", showlegend=False))
        for k, tr in enumerate(tracks):
            t, x = thin_samples(tr.t, tr.states)
            lat, lon, _ = (np.asarray(a) for a in geodetic(x, epoch, t))
            lo, la = split_at_dateline(lon, lat)
            ground.add_trace(go.Scatter(x=lo, y=la, mode="lines", name=tr.name, hoverinfo="skip",
                                        line=dict(color=TRACK_COLOURS[k % len(TRACK_COLOURS)], width=1.5,
                                                  dash="solid" if k == 0 else "dot")))
        if burns:
            blat, blon, _ = (np.asarray(a) for a in geodetic(np.array([b.r for b in burns]), epoch,
                                                               np.array([b.t for b in burns])))
            ground.add_trace(go.Scatter(x=blon, y=blat, mode="markers+text", name="impulses (size: |dv|)",
                                        text=[str(k + 1) for k in range(len(burns))], textposition="top right",
                                        marker=dict(size=8 + 22 * dvs / max(dvs.max(), 1e-12), color="rgba(0,0,0,0)",
                                                    line=dict(color="#ff4d6d", width=2)),
                                        hovertext=[b.text for b in burns], hoverinfo="text"))
        track_ll = []
        for k, pos in enumerate(positions):
            lat, lon, _ = (np.asarray(a) for a in geodetic(pos, epoch, frames_t))
            track_ll.append((lon, lat))
            ground.add_trace(go.Scatter(x=lon[:1], y=lat[:1], mode="markers", name=f"{tracks[k].name} now",
                                        showlegend=False, marker=dict(size=10 if k == 0 else 8,
                                                                      color=TRACK_COLOURS[k % len(TRACK_COLOURS)],
                                                                      symbol="diamond" if k == 0 else "circle",
                                                                      line=dict(color="white", width=1))))
        ground.update_layout(
            paper_bgcolor=BACKGROUND, plot_bgcolor="#111a2e", font=dict(color="#e0e6ef", size=11),
            margin=dict(l=45, r=10, t=30, b=35), title=dict(text="Ground track (geodetic, deg)", x=0.01),
            xaxis=dict(range=[-180, 180], dtick=30, gridcolor="#253044", zerolinecolor="#3a4a6e", title="longitude (deg)"),
            yaxis=dict(range=[-90, 90], dtick=30, gridcolor="#253044", zerolinecolor="#3a4a6e", title="latitude (deg)"),
            legend=dict(orientation="h", y=1.02, x=1.0, xanchor="right", yanchor="bottom"))
        figs["ground"] = ground

    lead = tracks[0]
    t, x = thin_samples(lead.t, lead.states)
    coe = np.asarray(rv_to_coe(x, central.mu))
    names = ["a (km)", "e", "i (deg)", "RAAN (deg)", "arg. of perigee (deg)", "true anomaly (deg)"]
    elements = make_subplots(rows=3, cols=2, shared_xaxes=True, subplot_titles=names, vertical_spacing=0.1)
    series = [coe[:, 0], coe[:, 1], np.degrees(coe[:, 2]), continuous_deg(coe[:, 3]), continuous_deg(coe[:, 4]),
              unwrap_breaks(np.degrees(coe[:, 5]))]
    for k, (values, span) in enumerate(zip(series, (1.0, 1e-4, 0.1, 0.1, 0.1, None))):
        elements.add_trace(go.Scatter(x=t / 3600.0, y=values, mode="lines", line=dict(color="#ffd166", width=1.5),
                                      name=names[k], showlegend=False), row=k // 2 + 1, col=k % 2 + 1)
        if span is not None and np.nanmax(values) - np.nanmin(values) < span:  # constant but for rounding
            mid = 0.5 * (np.nanmax(values) + np.nanmin(values))
            elements.update_yaxes(range=[mid - span, mid + span], row=k // 2 + 1, col=k % 2 + 1)
    elements.update_layout(paper_bgcolor=BACKGROUND, plot_bgcolor="#111a2e", font=dict(color="#e0e6ef", size=11),
                           margin=dict(l=55, r=10, t=50, b=40),
                           title=dict(text=f"Osculating elements of the {lead.name} (GCRF)", x=0.01))
    elements.update_xaxes(gridcolor="#253044", zerolinecolor="#3a4a6e", exponentformat="none")
    elements.update_yaxes(gridcolor="#253044", zerolinecolor="#3a4a6e", exponentformat="none", separatethousands=True)
    elements.update_xaxes(title_text="t (h)", row=3)

    states = make_subplots(rows=2, cols=1, shared_xaxes=True, subplot_titles=["position (km)", "velocity (km/s)"])
    comp_colours = ("#ef476f", "#06d6a0", "#118ab2")
    for k, tr in enumerate(tracks[:2]):
        tt, xx = thin_samples(tr.t, tr.states)
        for i, c in enumerate("xyz"):
            for row, off, unit in ((1, 0, ""), (2, 3, "v")):
                states.add_trace(go.Scatter(x=tt / 3600.0, y=xx[:, off + i], mode="lines",
                                            name=f"{tr.name} {unit}{c}", legendgroup=tr.name,
                                            showlegend=row == 1,
                                            line=dict(color=comp_colours[i], width=1.5, dash="solid" if k == 0 else "dot")),
                                 row=row, col=1)
    states.update_layout(paper_bgcolor=BACKGROUND, plot_bgcolor="#111a2e", font=dict(color="#e0e6ef", size=11),
                         margin=dict(l=55, r=10, t=50, b=40), title=dict(text="State (GCRF)", x=0.01),
                         legend=dict(font=dict(size=10)))
    states.update_xaxes(gridcolor="#253044", zerolinecolor="#3a4a6e")
    states.update_xaxes(title_text="t (h)", row=2)
    states.update_yaxes(gridcolor="#253044", zerolinecolor="#3a4a6e")
    for fig in (elements, states):  # a time cursor in each panel, moved by the slider
        axes = sorted({tr.xaxis for tr in fig.data})
        fig.update_layout(shapes=[dict(type="line", xref=ax, yref=f"{ax.replace('x', 'y')} domain", x0=hours[0],
                                       x1=hours[0], y0=0, y1=1, line=dict(color="#ffffff", width=1, dash="dot"))
                                  for ax in axes])
    figs["elements"], figs["states"] = elements, states

    matrices = itrf_to_gcrf_matrices(epoch, frames_t) if earth else None  # one per frame
    data = {
        "t": _nan_list(frames_t), "epoch": epoch, "extent": extent,
        "movers": movers, "positions": [[_nan_list(p[:, i]) for i in range(3)] for p in positions],
        "rotating": rotating, "itrf_to_gcrf": None if matrices is None else _nan_list(matrices),
        "ground_movers": None if ground is None else list(range(len(ground.data) - len(tracks), len(ground.data))),
        "ground_positions": [] if ground is None else [[_nan_list(lo), _nan_list(la)] for lo, la in track_ll],
        "burn_times": [float(b.t) for b in burns],
    }
    blocks = "\n".join(f'<script type="application/json" id="fig-{k}">{_script_safe(f.to_json())}</script>'
                       for k, f in figs.items())
    rows = "".join(
        f'<tr data-t="{r["t_s"]}">' + "".join(f"<td>{html.escape(str(v))}</td>" for k, v in r.items() if k != "t_s")
        + "</tr>" for r in table_rows)
    head = "".join(f"<th>{html.escape(k)}</th>" for k in (table_rows[0] if table_rows else {}) if k != "t_s")
    page = _PAGE.format(
        title=html.escape(title), summary=html.escape(summary), plotly_version=plotly.__version__,
        plotlyjs=_plotly_js(), blocks=blocks, data=_script_safe(json.dumps(data, allow_nan=False)),
        table=f"<table id='impulses'><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>" if rows else "",
        ground_div='<div id="ground" class="panel"></div>' if ground is not None else "",
        controller=_CONTROLLER)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path


def write_orbit_report(path, label: str, epoch: str, central: Body, ts, states, summary: str = "") -> Path:
    """report.html of one orbit: 3D view, ground track (Earth), element and state histories."""
    return write_report_html(path, title=label, summary=summary or f"epoch {epoch}; {len(ts)} samples over "
                             f"{(ts[-1] - ts[0]) / 3600:.3f} h", epoch=epoch, central=central,
                             tracks=[Track("satellite", np.asarray(ts, float), np.asarray(states, float))])


def _script_safe(text: str) -> str:
    return text.replace("</", "<\\/")


def _plotly_js() -> str:
    from plotly.offline import get_plotlyjs

    return _script_safe(get_plotlyjs())


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<script>
  window.homaErrors = [];
  window.addEventListener("error", e => window.homaErrors.push(String(e.message)));
  const _consoleError = console.error;
  console.error = (...a) => {{ window.homaErrors.push(a.join(" ")); _consoleError(...a); }};
</script>
<style>
  body {{ background: #0d1321; color: #e0e6ef; font: 14px system-ui, sans-serif; margin: 0; }}
  header {{ padding: 8px 14px 4px; }} h1 {{ font-size: 18px; margin: 0 0 2px; }} .summary {{ color: #9aa7bd; }}
  #controls {{ display: flex; gap: 10px; align-items: center; padding: 6px 14px; background: #151d31;
              position: sticky; top: 0; z-index: 5; }}
  #controls input[type=range] {{ flex: 1; }} button {{ background: #253455; color: #e0e6ef; border: 1px solid #3a4a6e;
              border-radius: 4px; padding: 3px 10px; cursor: pointer; }} button.on {{ background: #3d5a99; }}
  #clock {{ font-variant-numeric: tabular-nums; min-width: 330px; }}
  .grid {{ display: grid; grid-template-columns: 1.25fr 1fr; gap: 6px; padding: 6px; }}
  #scene {{ height: 640px; }} #ground {{ height: 640px; }} .panel {{ min-width: 0; }}
  #elements, #states {{ height: 520px; }}
  table {{ border-collapse: collapse; margin: 6px 14px 20px; font-variant-numeric: tabular-nums; }}
  td, th {{ border-bottom: 1px solid #253044; padding: 3px 10px; text-align: right; }}
  tr.past td {{ color: #7d8aa3; }} tr.next td {{ background: #2b2140; }} tbody tr {{ cursor: pointer; }}
  footer {{ color: #6c7a93; padding: 0 14px 14px; font-size: 12px; }}
</style>
<script>{plotlyjs}</script>
</head><body data-status="loading">
<header><h1>{title}</h1><div class="summary">{summary}</div></header>
<div id="controls">
  <button id="play">play</button>
  <input id="slider" type="range" min="0" max="599" value="0" step="1" aria-label="time">
  <span id="clock"></span>
  <label>speed <select id="speed"><option value="1">1x</option><option value="3" selected>3x</option>
  <option value="10">10x</option></select></label>
  <span>camera</span><button data-camera="free" class="on">free</button><button data-camera="inertial">inertial</button>
  <button data-camera="follow">follow</button>
</div>
<div class="grid"><div id="scene" class="panel"></div>{ground_div}
<div id="elements" class="panel"></div><div id="states" class="panel"></div></div>
{table}
<footer>homa_jax report; plotly.js {plotly_version} inside, works offline. Drag to turn the view, scroll to zoom;
click a row of the table or a point of a history to jump to that time.</footer>
{blocks}
<script type="application/json" id="homa-data">{data}</script>
<script>{controller}</script>
</body></html>
"""

_CONTROLLER = r"""
(function () {
  const D = JSON.parse(document.getElementById("homa-data").textContent);
  const fig = k => { const el = document.getElementById("fig-" + k); return el && JSON.parse(el.textContent); };
  const config = {displaylogo: false, responsive: true};
  const divs = {}, drawn = [];
  window.addEventListener("unhandledrejection", e => window.homaErrors.push(String(e.reason)));
  for (const k of ["scene", "ground", "elements", "states"]) {
    const f = fig(k);
    if (f) { divs[k] = document.getElementById(k); drawn.push(Plotly.newPlot(divs[k], f.data, f.layout, config)); }
  }
  const N = D.t.length, slider = document.getElementById("slider"), clock = document.getElementById("clock");
  slider.max = N - 1;
  const epoch = Date.parse(D.epoch.replace(/Z?$/, "Z"));
  let camera = "free", playing = false, frame = 0;
  const rows = Array.from(document.querySelectorAll("#impulses tbody tr"));

  function rotated(i) {
    const m = D.itrf_to_gcrf.slice(9 * i, 9 * i + 9), out = {x: [], y: [], z: [], index: []};
    for (const name in D.rotating) {
      const r = D.rotating[name], xs = [], ys = [], zs = [];
      for (let j = 0; j < r.xyz[0].length; j++) {
        const a = r.xyz[0][j], b = r.xyz[1][j], c = r.xyz[2][j];
        if (a === null) { xs.push(null); ys.push(null); zs.push(null); continue; }
        xs.push(m[0] * a + m[1] * b + m[2] * c); ys.push(m[3] * a + m[4] * b + m[5] * c);
        zs.push(m[6] * a + m[7] * b + m[8] * c);
      }
      out.x.push(xs); out.y.push(ys); out.z.push(zs); out.index.push(r.index);
    }
    return out;
  }

  function show(i) {
    frame = i;
    const t = D.t[i];
    const x = [], y = [], z = [];
    for (const p of D.positions) { x.push([p[0][i]]); y.push([p[1][i]]); z.push([p[2][i]]); }
    if (D.itrf_to_gcrf) {
      const r = rotated(i);
      Plotly.restyle(divs.scene, {x: x.concat(r.x), y: y.concat(r.y), z: z.concat(r.z)}, D.movers.concat(r.index));
    } else {
      Plotly.restyle(divs.scene, {x: x, y: y, z: z}, D.movers);
    }
    if (camera === "follow") follow(i);
    if (divs.ground) {
      Plotly.restyle(divs.ground, {x: D.ground_positions.map(p => [p[0][i]]), y: D.ground_positions.map(p => [p[1][i]])},
                     D.ground_movers);
    }
    for (const k of ["elements", "states"]) {
      const n = divs[k].layout.shapes.length, upd = {};
      for (let s = 0; s < n; s++) { upd[`shapes[${s}].x0`] = t / 3600; upd[`shapes[${s}].x1`] = t / 3600; }
      Plotly.relayout(divs[k], upd);
    }
    const date = new Date(epoch + t * 1000).toISOString().replace("T", " ").slice(0, 19);
    clock.textContent = `t = ${t.toFixed(0)} s = ${(t / 3600).toFixed(3)} h   ${date} UTC`;
    rows.forEach(row => {
      const tb = parseFloat(row.dataset.t);
      row.classList.toggle("past", tb < t);
      row.classList.toggle("next", tb >= t && !rows.some(o => parseFloat(o.dataset.t) >= t && parseFloat(o.dataset.t) < tb));
    });
    slider.value = i;
    document.body.dataset.frame = i;
  }

  function follow(i) {
    const p = D.positions[0], s = 1 / (2 * D.extent);  // scene units: the cube of side 2 * extent is 1 wide
    const c = {x: p[0][i] * s, y: p[1][i] * s, z: p[2][i] * s};
    const n = Math.hypot(c.x, c.y, c.z) || 1;
    const eye = {x: c.x + 0.35 * c.x / n, y: c.y + 0.35 * c.y / n, z: c.z + 0.35 * c.z / n + 0.1};
    Plotly.relayout(divs.scene, {"scene.camera.center": c, "scene.camera.eye": eye});
  }

  function frameAt(t) {
    let best = 0;
    for (let j = 0; j < N; j++) if (Math.abs(D.t[j] - t) < Math.abs(D.t[best] - t)) best = j;
    return best;
  }

  slider.addEventListener("input", () => show(parseInt(slider.value)));
  const play = document.getElementById("play");
  play.addEventListener("click", () => { playing = !playing; play.textContent = playing ? "pause" : "play"; tick(); });
  function tick() {
    if (!playing) return;
    const step = parseInt(document.getElementById("speed").value);
    show((frame + step) % N);
    setTimeout(() => requestAnimationFrame(tick), 40);
  }
  document.querySelectorAll("button[data-camera]").forEach(b => b.addEventListener("click", () => {
    camera = b.dataset.camera;
    document.querySelectorAll("button[data-camera]").forEach(o => o.classList.toggle("on", o === b));
    if (camera === "inertial") {
      Plotly.relayout(divs.scene, {"scene.camera": {eye: {x: 0.85, y: 0.85, z: 0.5}, center: {x: 0, y: 0, z: 0},
                                                   up: {x: 0, y: 0, z: 1}}});
    } else if (camera === "follow") follow(frame);
  }));
  rows.forEach(row => row.addEventListener("click", () => show(frameAt(parseFloat(row.dataset.t)))));
  for (const k of ["elements", "states"]) divs[k].on("plotly_click", ev => show(frameAt(ev.points[0].x * 3600)));

  Promise.all(drawn).then(() => {
    const hash = new URLSearchParams(location.hash.slice(1));  // report.html#t=0.5 opens half way through
    const start = hash.has("t") ? Math.round(parseFloat(hash.get("t")) * (N - 1)) : 0;
    slider.value = Math.min(Math.max(start, 0), N - 1);
    slider.dispatchEvent(new Event("input"));  // as a user moving the slider
    if (hash.get("camera")) document.querySelector(`button[data-camera=${hash.get("camera")}]`).click();
    document.body.dataset.readyMs = Math.round(performance.now());
    document.body.dataset.status = window.homaErrors.length ? "error: " + window.homaErrors.join("; ") : "ready";
  }).catch(e => { window.homaErrors.push(String(e)); document.body.dataset.status = "error: " + e; });
})();
"""
