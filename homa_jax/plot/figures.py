"""Matplotlib figures of the HOMA paper: orbit views, ground tracks, histories and anomalies."""
from __future__ import annotations

from functools import lru_cache
from importlib import resources
from pathlib import Path

import matplotlib.pyplot as plt  # without a display matplotlib falls back to Agg by itself
import numpy as np

from ..constants import EARTH, Body


def save(fig, path) -> Path:
    """Save a figure (PNG unless the suffix says otherwise), creating the folder; returns the path."""
    path = Path(path)
    if not path.suffix:
        path = path.with_suffix(".png")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    return path


def _finish(fig, path):
    if path is not None:
        save(fig, path)
    return fig


@lru_cache(maxsize=1)
def coastlines():
    """Natural Earth 1:110m coastlines (lon, lat in degrees, NaN-separated), shipped with the package."""
    with resources.files("homa_jax.plot").joinpath("data/ne_110m_coastline.npz").open("rb") as f:
        data = np.load(f)
        return data["lon"].astype(float), data["lat"].astype(float)


def sphere_grid(radius, n_lon=40, n_lat=20):
    """x, y, z (n_lat, n_lon) of a sphere's surface, for drawing the central body."""
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n_lon), np.linspace(0, np.pi, n_lat))
    return radius * np.cos(u) * np.sin(v), radius * np.sin(u) * np.sin(v), radius * np.cos(v)


def body_fixed_xyz(lon_deg, lat_deg, radius):
    """(N, 3) body-fixed points at longitudes and latitudes (deg) on a sphere; NaN stays NaN."""
    lon, lat = np.radians(lon_deg), np.radians(lat_deg)
    return radius * np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], axis=-1)


def _with_frame(title, frame):
    return title if frame in title else f"{title} ({frame})"


def _box(centre, text, fontsize, pad=1.5):
    """(x0, y0, x1, y1) in points around a label of `text` centred at `centre` (points)."""
    w, h = 0.62 * fontsize * len(text) + 2 * pad, fontsize + 2 * pad
    return centre[0] - w / 2, centre[1] - h / 2, centre[0] + w / 2, centre[1] + h / 2


def _overlaps(a, b):
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def place_labels(ax, xy, texts, radii_pt=None, fontsize=8):
    """Labels next to the points xy (M, 2) in ax's 2D data coordinates (a 3D axes' projected ones), each at
    the first of a ring of offsets around its point where it overlaps neither an earlier label nor any point
    (points of radius radii_pt, in points); those pushed beyond the first ring get a leader line."""
    xy = np.atleast_2d(np.asarray(xy, float))
    ax.apply_aspect()  # the transform of the final layout (an equal aspect changes it when drawn)
    to_pt = 72.0 / ax.figure.dpi
    pts = ax.transData.transform(xy) * to_pt
    radii = np.full(len(xy), 3.0) if radii_pt is None else np.broadcast_to(np.asarray(radii_pt, float), (len(xy),))
    dots = [(x - r, y - r, x + r, y + r) for (x, y), r in zip(pts, radii)]
    angles = np.radians([45, 135, -45, -135, 90, -90, 0, 180])
    taken, artists = [], []
    for j, text in enumerate(texts):
        candidates = []  # (ring, offset in points, box), nearest ring first
        for ring, step in enumerate((1.0, 2.0, 3.2, 4.6)):
            dist = radii[j] + step * (0.5 * fontsize + 3.0)
            for a in angles:
                offset = (dist * np.cos(a), dist * np.sin(a))
                candidates.append((ring, offset, _box(pts[j] + offset, text, fontsize)))
        free = (c for c in candidates if not any(_overlaps(c[2], b) for b in taken + dots))
        ring, offset, box = next(free, candidates[-1])  # crowded everywhere: the outermost place
        taken.append(box)
        arrow = dict(arrowstyle="-", lw=0.6, color="0.3", shrinkA=0, shrinkB=radii[j]) if ring > 0 else None
        artists.append(ax.annotate(text, xy[j], xytext=offset, textcoords="offset points", ha="center",
                                   va="center", fontsize=fontsize, arrowprops=arrow, zorder=6))
    return artists


def plot_orbit_3d(trajectories, body: Body = EARTH, labels=None, points=None, point_labels=None,
                  title=None, path=None, frame: str = "GCRF", points_label: str | None = None, linestyles=None):
    """3D view of one or more trajectories (each (N, 6) or (N, 3), km, in `frame`) around the central body.

    linestyles: one per trajectory (default solid), e.g. dashed for orbits drawn over a transfer that
    follows them for a while. The frame is added to the title unless the title names it.
    points: optional (M, 3) positions to mark (impulses, apsides), named `points_label` in the legend if given;
    point_labels: their labels, placed so that they do not overprint. The trajectories are drawn over the
    (translucent) body, so that an orbit close to its surface stays visible."""
    from mpl_toolkits.mplot3d import proj3d

    trajs = [np.asarray(t) for t in (trajectories if isinstance(trajectories, (list, tuple)) else [trajectories])]
    fig = plt.figure(figsize=(7, 7))
    ax = fig.add_subplot(projection="3d")
    ax.computed_zorder = False  # draw in the order given: orbits over the body, markers over the orbits
    R = body.radius
    ax.plot_surface(*sphere_grid(R), color="tab:blue", alpha=0.2, linewidth=0, zorder=1)
    for k, t in enumerate(trajs):
        label = labels[k] if labels is not None else None
        style = linestyles[k] if linestyles is not None else "-"
        ax.plot(t[:, 0], t[:, 1], t[:, 2], style, lw=1.4, label=label, zorder=3)
    extent = max(R, max(np.nanmax(np.abs(t[:, :3])) for t in trajs))
    for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        setter(-extent, extent)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel(f"x {frame} (km)")
    ax.set_ylabel(f"y {frame} (km)")
    ax.set_zlabel(f"z {frame} (km)")
    ax.set_title(_with_frame(title or f"Orbit around the {body.name.capitalize()}", frame))
    if points is not None:
        p = np.atleast_2d(np.asarray(points))
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], color="red", s=25, depthshade=False, zorder=5, label=points_label)
        if point_labels:
            fig.canvas.draw()  # the projection of the final view, to place the labels in it
            x2, y2, _ = proj3d.proj_transform(p[:, 0], p[:, 1], p[:, 2], ax.get_proj())
            place_labels(ax, np.stack([x2, y2], axis=-1), list(point_labels), radii_pt=3.0)
    if labels is not None:
        ax.legend(loc="upper left", fontsize=8)
    return _finish(fig, path)


def split_at_dateline(lon, lat):
    """Insert NaN where the track jumps across +-180 deg, so it is not drawn across the map."""
    lon, lat = np.asarray(lon, float), np.asarray(lat, float)
    jumps = np.where(np.abs(np.diff(lon)) > 180.0)[0] + 1
    return np.insert(lon, jumps, np.nan), np.insert(lat, jumps, np.nan)


def plot_ground_track(lat_deg, lon_deg, labels=None, markers=None, marker_sizes=None, marker_labels=None,
                      title="Ground track", path=None, markers_label: str = "impulses (area ~ |dv|)"):
    """Ground track(s) on a world map with coastlines, wrapped at the date line; geodetic latitude and
    Earth-fixed (ITRF) longitude, as `homa_jax.geodetic` gives them.

    lat_deg, lon_deg: arrays (N,) or lists of them. markers: optional (M, 2) [lat, lon] points
    (e.g. impulses), sized by marker_sizes, named markers_label in the legend and labelled by
    marker_labels without overprinting."""
    lats = lat_deg if isinstance(lat_deg, (list, tuple)) else [lat_deg]
    lons = lon_deg if isinstance(lon_deg, (list, tuple)) else [lon_deg]
    fig, ax = plt.subplots(figsize=(11, 5.5))
    clon, clat = coastlines()
    ax.plot(clon, clat, color="0.35", lw=0.6)
    ax.set_xlim(-180, 180)
    ax.set_ylim(-90, 90)
    ax.set_aspect("equal")
    for k, (la, lo) in enumerate(zip(lats, lons)):
        lo_s, la_s = split_at_dateline(lo, la)
        line, = ax.plot(lo_s, la_s, lw=1.3, label=labels[k] if labels else None)
        ax.plot(lo_s[0], la_s[0], "o", color=line.get_color(), ms=5)
    if markers is not None:
        m = np.atleast_2d(np.asarray(markers, float))
        sizes = np.full(len(m), 40.0) if marker_sizes is None else \
            40 + 260 * np.asarray(marker_sizes) / max(np.max(marker_sizes), 1e-12)
        ax.scatter(m[:, 1], m[:, 0], s=sizes, facecolors="none", edgecolors="red", lw=1.5, zorder=5,
                   label=markers_label)
        if marker_labels:
            place_labels(ax, m[:, ::-1], list(marker_labels), radii_pt=0.5 * np.sqrt(sizes))
    ax.set_xticks(np.arange(-180, 181, 30))
    ax.set_yticks(np.arange(-90, 91, 30))
    ax.set_xlabel("longitude (deg, ITRF)")
    ax.set_ylabel("geodetic latitude (deg)")
    ax.grid(alpha=0.3)
    ax.set_title(title)
    if labels or markers is not None:  # below the map, never over it; one row unless the names are long
        names = [h.get_label() for h in ax.get_legend_handles_labels()[0]]
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=8, frameon=False,
                  ncol=len(names) if sum(map(len, names)) < 90 else 1)
    return _finish(fig, path)


_COMPONENT_COLOURS = ("tab:blue", "tab:orange", "tab:green")


def plot_state_history(t_s, states, labels=None, title="Position and velocity", path=None, frame: str = "GCRF"):
    """Position and velocity components in `frame` (added to the title unless it names it) against time
    (hours); states (N, 6) or a list of them.

    Each component has one colour, and each trajectory one line style (solid, dashed, dotted), so that the
    same component of two spacecraft reads as a pair; labels name the trajectories (needed for more than one)."""
    series = states if isinstance(states, (list, tuple)) else [states]
    if labels is None and len(series) > 1:
        labels = [f"#{k + 1}" for k in range(len(series))]
    t_h = np.asarray(t_s) / 3600.0
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for k, s in enumerate(series):
        s = np.asarray(s)
        style = ("-", "--", ":")[k % 3]
        name = f" {labels[k]}" if labels else ""
        for j, comp in enumerate("xyz"):
            colour = _COMPONENT_COLOURS[j]
            axes[0].plot(t_h, s[:, j], style, color=colour, label=f"{comp}{name}")
            axes[1].plot(t_h, s[:, 3 + j], style, color=colour, label=f"v{comp}{name}")
    axes[0].set_ylabel(f"position {frame} (km)")
    axes[1].set_ylabel(f"velocity {frame} (km/s)")
    axes[1].set_xlabel("time (h)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the axes, not over the data
    axes[0].set_title(_with_frame(title, frame))
    fig.tight_layout()
    return _finish(fig, path)


def unwrap_breaks(deg):
    """Angles (deg) with NaN inserted where they wrap by more than 180 deg, so lines do not cross the plot."""
    deg = np.asarray(deg, float)
    out = deg.copy()
    out[1:][np.abs(np.diff(deg)) > 180.0] = np.nan
    return out


def continuous_deg(angle_rad):
    """An angle in degrees without jumps at 0/360 (it may leave [0, 360) as it drifts); starts in [0, 360)."""
    deg = np.degrees(np.unwrap(np.asarray(angle_rad, float)))
    return deg - 360.0 * np.floor(np.nanmedian(deg) / 360.0 + 1e-9)


def plot_element_history(t_s, coe, title="Osculating classical elements (GCRF)", path=None):
    """a, e, i, RAAN, argp and true anomaly against time; coe (N, 6) in km and radians (`rv_to_coe` of
    states in GCRF: say which elements they are in the title)."""
    coe = np.asarray(coe)
    t_h = np.asarray(t_s) / 3600.0
    names = ["a (km)", "e", "i (deg)", "RAAN (deg)", "argp (deg)", "true anomaly (deg)"]
    fig, axes = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    for j, ax in enumerate(axes.T.ravel()):
        # RAAN and argp drift through 0/360 (nearly equatorial or circular orbits): drawn continuous
        values = coe[:, j] if j < 2 else continuous_deg(coe[:, j]) if j in (3, 4) else \
            unwrap_breaks(np.degrees(coe[:, j])) if j == 5 else np.degrees(coe[:, j])
        ax.plot(t_h, values, lw=1.2)
        # a constant element gets a plain axis of a readable span, not an offset like 1e-8+1.4e4
        ax.ticklabel_format(axis="y", useOffset=False, style="plain")
        span, mid = (1.0, 1e-4, 0.1, 0.1, 0.1, 0.0)[j], 0.5 * (np.nanmax(values) + np.nanmin(values))
        if np.nanmax(values) - np.nanmin(values) < span:
            ax.set_ylim(mid - span / 2, mid + span / 2)
        ax.set_ylabel(names[j])
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (h)")
    fig.suptitle(title)
    fig.tight_layout()
    return _finish(fig, path)


def plot_anomalies(t_s, mean, eccentric, true, fpa, title="Anomalies and flight path angle", path=None):
    """Mean, eccentric and true anomaly and flight path angle (radians in, degrees drawn) against time."""
    t_h = np.asarray(t_s) / 3600.0
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for values, name in ((mean, "mean"), (eccentric, "eccentric"), (true, "true")):
        axes[0].plot(t_h, np.degrees(np.mod(np.asarray(values), 2 * np.pi)), label=f"{name} anomaly")
    axes[0].set_ylabel("anomaly (deg)")
    axes[0].legend()
    axes[1].plot(t_h, np.degrees(np.asarray(fpa)), color="tab:red")
    axes[1].set_ylabel("flight path angle (deg)")
    axes[1].set_xlabel("time (h)")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    return _finish(fig, path)
