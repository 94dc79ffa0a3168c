"""Animations as HOMA saves them: the 3D view and the ground track while the spacecraft move.

MP4 when ffmpeg is on the machine, GIF (pillow) otherwise. The still parts of a figure are drawn once;
each frame redraws only what moves (matplotlib's blitting), since redrawing axes and labels dominates.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..constants import EARTH, Body
from .figures import body_fixed_xyz, coastlines, sphere_grid, split_at_dateline
from .viewer import TRACK_COLOURS, Track, itrf_to_gcrf_matrices, positions_at, thin_samples

FRAMES = 120
FPS = 20
DPI = 90


def animate_3d(path, tracks: Sequence[Track], central: Body = EARTH, epoch: str | None = None,
               title: str = "", frames: int = FRAMES) -> Path:
    """The 3D view (GCRF) with the spacecraft moving and, for the Earth, its coastlines turning.

    path: the file to write without suffix or with any; the suffix becomes .mp4 or .gif.
    Returns the path written."""
    import matplotlib.pyplot as plt

    t0, t1 = min(tr.t[0] for tr in tracks), max(tr.t[-1] for tr in tracks)
    frames_t = np.linspace(t0, t1, frames)
    positions = [positions_at(tr, frames_t) for tr in tracks]
    fig = plt.figure(figsize=(6.4, 6.4))
    ax = fig.add_subplot(projection="3d")
    R = central.radius
    ax.plot_surface(*sphere_grid(R), color="tab:blue", alpha=0.3, linewidth=0)
    coast = None
    if central.name == EARTH.name and epoch is not None:
        fixed = body_fixed_xyz(*coastlines(), 1.003 * R)
        turn = itrf_to_gcrf_matrices(epoch, frames_t)
        coast_line, = ax.plot(*fixed.T, color="0.25", lw=0.5, animated=True)
        coast = (coast_line, fixed, turn)
    trails, dots = [], []
    for k, (tr, pos) in enumerate(zip(tracks, positions)):
        colour = TRACK_COLOURS[k % len(TRACK_COLOURS)] if k else "tab:orange"
        ax.plot(*tr.states[:, :3].T, color=colour, lw=0.6, alpha=0.35)
        trails.append(ax.plot([], [], [], color=colour, lw=1.6, label=tr.name, animated=True)[0])
        dots.append(ax.plot([], [], [], "o", color=colour, ms=6, mec="k", animated=True)[0])
    extent = max(R * 1.2, max(np.nanmax(np.abs(tr.states[:, :3])) for tr in tracks))
    for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        setter(-extent, extent)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")
    ax.set_zlabel("z (km)")
    ax.legend(loc="upper left", fontsize=8)
    heading = fig.suptitle("", fontsize=10, animated=True)

    dense = [thin_samples(tr.t, tr.states[:, :3]) for tr in tracks]

    def draw(i):
        for (t, x), pos, trail, dot in zip(dense, positions, trails, dots):
            trail.set_data_3d(*np.concatenate([x[t < frames_t[i]], pos[i : i + 1]]).T)
            dot.set_data_3d(*pos[i : i + 1].T)
        if coast is not None:
            line, fixed, turn = coast
            line.set_data_3d(*(fixed @ turn[i].T).T)
        heading.set_text(f"{title}\nGCRF, t = {frames_t[i] / 3600:.2f} h".strip())
        return ([coast[0]] if coast else []) + trails + dots + [heading]

    return _save(fig, draw, frames, path)


def animate_ground_track(path, tracks: Sequence[Track], epoch: str, burns: Sequence = (), title: str = "",
                         frames: int = FRAMES) -> Path:
    """The ground track drawn as the spacecraft fly, with the impulses (burns: times) marked once passed."""
    import matplotlib.pyplot as plt

    from ..frames import geodetic

    t0, t1 = min(tr.t[0] for tr in tracks), max(tr.t[-1] for tr in tracks)
    frames_t = np.linspace(t0, t1, frames)
    lls = [tuple(np.asarray(a) for a in geodetic(positions_at(tr, frames_t), epoch, frames_t)[:2]) for tr in tracks]
    dense = []
    for tr in tracks:
        t, x = thin_samples(tr.t, tr.states[:, :3])
        dense.append((t, *(np.asarray(a) for a in geodetic(x, epoch, t)[:2])))
    fig, ax = plt.subplots(figsize=(9, 4.8))
    clon, clat = coastlines()
    ax.plot(clon, clat, color="0.5", lw=0.5)
    trails, dots = [], []
    for k, tr in enumerate(tracks):
        colour = TRACK_COLOURS[k % len(TRACK_COLOURS)] if k else "tab:orange"
        trails.append(ax.plot([], [], color=colour, lw=1.4, label=tr.name, animated=True)[0])
        dots.append(ax.plot([], [], "o", color=colour, ms=7, mec="k", animated=True)[0])
    burn_t = np.asarray([b for b in burns], float)
    if burn_t.size:
        blat, blon, _ = (np.asarray(a) for a in geodetic(positions_at(tracks[0], burn_t), epoch, burn_t))
    marks = ax.scatter(np.zeros(0), np.zeros(0), s=80, facecolors="none", edgecolors="red", lw=1.5, animated=True,
                       label="impulses" if burn_t.size else None)  # no legend entry for an orbit without burns
    ax.set_xlim(-180, 180)
    ax.set_ylim(-90, 90)
    ax.set_xticks(np.arange(-180, 181, 30))
    ax.set_yticks(np.arange(-90, 91, 30))
    ax.set_xlabel("longitude (deg)")
    ax.set_ylabel("geodetic latitude (deg)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    heading = fig.suptitle("", fontsize=10, animated=True)

    def draw(i):
        for (lat, lon), (t, dlat, dlon), trail, dot in zip(lls, dense, trails, dots):
            past = t < frames_t[i]
            lo, la = split_at_dateline(np.append(dlon[past], lon[i]), np.append(dlat[past], lat[i]))
            trail.set_data(lo, la)
            dot.set_data(lon[i : i + 1], lat[i : i + 1])
        if burn_t.size:
            passed = burn_t <= frames_t[i] + 1e-9
            marks.set_offsets(np.stack([blon[passed], blat[passed]], 1) if passed.any() else np.empty((0, 2)))
        heading.set_text(f"{title}  t = {frames_t[i] / 3600:.2f} h".strip())
        return trails + dots + [marks, heading]

    return _save(fig, draw, frames, path)


def write_animations(out, tracks: Sequence[Track], central: Body, epoch: str, title: str = "",
                     burns: Sequence = ()) -> list[Path]:
    """animation_3d and, about the Earth, animation_ground_track (.mp4 or .gif) in the folder `out`."""
    out = Path(out)
    paths = [animate_3d(out / "animation_3d", tracks, central, epoch, title=title)]
    if central.name == EARTH.name:
        paths.append(animate_ground_track(out / "animation_ground_track", tracks, epoch, burns=burns, title=title))
    return paths


def _save(fig, draw, frames: int, path) -> Path:
    """Render the frames (draw(i) updates and returns the moving artists) to MP4 (ffmpeg) or GIF (pillow)."""
    import shutil
    import subprocess

    import matplotlib.pyplot as plt
    from PIL import Image

    fig.set_dpi(DPI)
    fig.canvas.draw()  # the still parts, once
    background = fig.canvas.copy_from_bbox(fig.bbox)
    images = []
    for i in range(frames):
        fig.canvas.restore_region(background)
        for artist in draw(i):
            fig.draw_artist(artist)
        images.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    ffmpeg = shutil.which("ffmpeg")
    path = Path(path).with_suffix(".mp4" if ffmpeg else ".gif")
    path.parent.mkdir(parents=True, exist_ok=True)
    if ffmpeg:
        h, w = (n - n % 2 for n in images[0].shape[:2])  # H.264 wants even sizes
        subprocess.run([ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
                        "-r", str(FPS), "-i", "-", "-pix_fmt", "yuv420p", "-vcodec", "libx264", str(path)],
                       input=b"".join(im[:h, :w].tobytes() for im in images), check=True)
    else:
        frames_p = [Image.fromarray(im).quantize(colors=128, method=Image.Quantize.FASTOCTREE) for im in images]
        frames_p[0].save(path, save_all=True, append_images=frames_p[1:], duration=int(1000 / FPS), loop=0)
    return path
