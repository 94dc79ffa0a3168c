"""Reports of a rendezvous plan: the paper's Table 2, plan.json / plan.csv, and Figs. 11-15."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from .. import __version__, ccsds

from ..elements import period, rv_to_coe
from ..frames import geodetic
from .plan import (SAMPLES_PER_ARC, RendezvousResult, dynamics_dict, dynamics_name, fly_plan, kepler_samples,
                   verify_plan)
from .problem import RendezvousProblem, rtn_basis


def impulse_table(result: RendezvousResult) -> list[dict]:
    """One row per impulse: time, geodetic latitude/longitude/altitude at the burn, |dv| (the paper's Table 2)."""
    p = result.problem
    states = _states_at_impulses(result)
    rows = []
    if p.central.name == "earth":
        lat, lon, alt = (np.asarray(a) for a in geodetic(states, p.epoch, result.times))
    else:
        lat = lon = np.full(len(result.times), np.nan)
        alt = np.linalg.norm(states[:, :3], axis=1) - p.central.radius
    for k, t in enumerate(result.times):
        rows.append({"impulse": k + 1, "t_s": float(t), "lat_deg": float(lat[k]), "lon_deg": float(lon[k]),
                     "alt_km": float(alt[k]), "dv_km_s": float(np.linalg.norm(result.dv[k])),
                     "dv_vector_km_s": [float(a) for a in result.dv[k]], "removed": not result.flown[k]})
    return rows


def format_table(result: RendezvousResult) -> str:
    lines = [f"{'impulse':>7s} {'time (s)':>11s} {'lat (deg)':>10s} {'lon (deg)':>10s} {'alt (km)':>10s} "
             f"{'|dv| (km/s)':>12s}"]
    for r in impulse_table(result):
        dv = f"{'removed':>12s}" if r["removed"] else f"{r['dv_km_s']:12.5f}"
        lines.append(f"{r['impulse']:7d} {r['t_s']:11.1f} {r['lat_deg']:10.3f} {r['lon_deg']:10.3f} "
                     f"{r['alt_km']:10.1f} {dv}")
    lines.append(f"{'total':>7s} {'':11s} {'':10s} {'':10s} {'':10s} {result.total_dv:12.5f}")
    if not result.flown.all():
        lines.append(_burns_flown(result))
    return "\n".join(lines)


def _burns_flown(result) -> str:
    removed = ", ".join(str(k + 1) for k in np.flatnonzero(~result.flown))
    return f"{int(result.flown.sum())} of {len(result.times)} burns flown (removed, not needed: {removed})"


def plan_dict(result: RendezvousResult) -> dict:
    """The plan as plan.json holds it, plus checks and provenance."""
    p = result.problem
    return _strict({
        "version": __version__,
        "epoch": p.epoch,
        "frame": "GCRF",
        "mu_km3_s2": p.central.mu,
        "dynamics": dynamics_dict(p),
        "chaser_state0": list(p.chaser_state0),
        "target_state0": list(p.target_state0),
        "scenario": p.name,
        "seed": result.settings.get("seed"),
        "optimizer": result.settings,
        "impulses": [{"t_s": float(t), "dv_km_s": [float(a) for a in dv], "dv_rtn_km_s": [float(a) for a in rtn],
                      "removed": not flown}
                     for t, dv, rtn, flown in zip(result.times, result.dv,
                                                  rtn_components(_states_at_impulses(result), result.dv), result.flown)],
        "rtn_frame": "radial, along-track (h x r), cross-track (h = r x v) of the chaser just before each burn",
        "total_dv_km_s": float(result.total_dv),
        "feasible": bool(result.feasible),
        "impulse_limit_km_s": p.dv_max_km_s,
        "horizon_s": p.horizon_s,
        "r_min_km": p.r_min_km,
        "verification": result.verification,
        "perturbed_stage": result.stage or None,
        "evaluations": int(result.evaluations),
        "seconds": float(result.seconds),
    })


def rtn_components(states, dv):
    """Impulses dv (N, 3) inertial as radial, along-track, cross-track components at the states (N, 6) before them."""
    return np.stack([np.sum(dv * np.asarray(u), axis=1) for u in rtn_basis(jnp.asarray(states))], axis=1)


def _strict(value):
    """JSON-safe: non-finite numbers become null (JSON has no NaN or Infinity)."""
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def write_plan(result: RendezvousResult, out: str | Path) -> tuple[Path, Path]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    j = out / "plan.json"
    j.write_text(json.dumps(plan_dict(result), indent=2, allow_nan=False))
    c = out / "plan.csv"
    with c.open("w", newline="") as f:
        f.write(f"# {result.problem.name}: epoch {result.problem.epoch}, frame GCRF, times in s from the epoch, "
                f"dynamics {dynamics_name(result.problem.dynamics)}, homa_jax {__version__}\n")
        w = csv.writer(f)
        w.writerow(["impulse", "t_s", "dvx_km_s", "dvy_km_s", "dvz_km_s", "dv_km_s", "lat_deg", "lon_deg", "alt_km"])
        for r in impulse_table(result):
            w.writerow([r["impulse"], r["t_s"], *r["dv_vector_km_s"], r["dv_km_s"], r["lat_deg"], r["lon_deg"], r["alt_km"]])
    return j, c


def write_ephemerides(result: RendezvousResult, out: str | Path, oem_format: str = "kvn") -> list[Path]:
    """chaser.oem (one segment per coast, split at the burns), target.oem and maneuvers.opm (CCSDS, UTC, GCRF);
    oem_format="xml" writes the OEMs in CCSDS XML as chaser.oem.xml and target.oem.xml."""
    if oem_format not in ccsds.OEM_SUFFIX:
        raise ValueError(f"oem_format must be one of {tuple(ccsds.OEM_SUFFIX)}, got {oem_format!r}")
    suffix = ccsds.OEM_SUFFIX[oem_format]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    p, flight = result.problem, _flight(result)
    arcs = [(t, x) for t, x in flight.arcs if t[-1] > t[0]]  # a burn at the epoch has no coast before it
    note = [f"{p.name}: {len(result.times)} impulses, total dv {result.total_dv:.6f} km/s, "
            f"dynamics {dynamics_name(p.dynamics)}, written by homa_jax {__version__}"]
    center = p.central.name.upper()
    paths = [ccsds.write_oem(out / f"chaser.{suffix}", p.epoch, [t for t, _ in arcs], [x for _, x in arcs],
                             object_name="chaser", center=center, format=oem_format, comments=note)]
    target = _tracks(result)[1]
    paths.append(ccsds.write_oem(out / f"target.{suffix}", p.epoch, target.t, target.states, object_name="target",
                                 center=center, format=oem_format, comments=note))
    flown = result.flown  # a removed burn is no maneuver
    paths.append(ccsds.write_opm_maneuvers(out / "maneuvers.opm", p.epoch, p.chaser_state0, result.times[flown],
                                           result.dv[flown], object_name="chaser", center=center, comments=note,
                                           numbers=np.flatnonzero(flown) + 1))
    return paths


PLAN_KEYS = ("version", "epoch", "mu_km3_s2", "dynamics", "chaser_state0", "target_state0", "impulses",
             "impulse_limit_km_s", "horizon_s", "r_min_km")


def read_plan(path: str | Path) -> RendezvousResult:
    """A plan.json written by `write_plan`, flown again (`fly_plan`) and verified.

    Raises ValueError naming what is wrong: not JSON, a missing key, a newer version, a model that cannot
    be rebuilt (user-defined force terms)."""
    from ..constants import BODIES
    from .scenario import DYNAMICS_KEYS, dynamics_from_dict

    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path} is not a plan.json (not JSON: {exc})") from None
    if not isinstance(d, dict):
        raise ValueError(f"{path} is not a plan.json (no object at the top)")
    for key in PLAN_KEYS:
        if key not in d:
            raise ValueError(f"{path}: the plan has no {key!r}; is it a homa_jax plan.json?")
    if _version_tuple(d["version"]) > _version_tuple(__version__):
        raise ValueError(f"{path}: 'version' {d['version']} is newer than this homa_jax ({__version__}); upgrade it")
    dyn = d["dynamics"]
    central = BODIES.get(dyn.get("central", "earth"))
    if central is None or abs(central.mu - d["mu_km3_s2"]) > 1e-9 * central.mu:
        raise ValueError(f"{path}: 'mu_km3_s2' {d['mu_km3_s2']} is no known central body's")
    if dyn.get("user_terms"):
        raise ValueError(f"{path}: the plan's model has user-defined force terms, which a file cannot rebuild")
    model = "two-body" if dyn.get("model", "two-body") == "two-body" else dynamics_from_dict(
        {k: v for k, v in dyn.items() if k in DYNAMICS_KEYS})
    try:
        times = np.array([i["t_s"] for i in d["impulses"]], float)
        dv = np.array([i["dv_km_s"] for i in d["impulses"]], float).reshape(len(times), 3)
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{path}: 'impulses' must be a list of {{\"t_s\": ..., \"dv_km_s\": [3 numbers]}}") from None
    problem = RendezvousProblem(d["chaser_state0"], d["target_state0"], impulses=len(times),
                                horizon_s=d["horizon_s"], dv_max_km_s=d["impulse_limit_km_s"], r_min_km=d["r_min_km"],
                                epoch=d["epoch"], central=central, name=d.get("scenario", path.parent.name),
                                dynamics=model)
    flight = fly_plan(problem, times, dv)
    check = verify_plan(problem, times, dv, flight)
    return RendezvousResult(problem, np.zeros(0), times, dv, float(np.linalg.norm(dv, axis=1).sum()), check["ok"],
                            check, flight=flight, settings=d.get("optimizer") or {})


def _version_tuple(text) -> tuple:
    return tuple(int(p) if p.isdigit() else 0 for p in str(text).split("."))


def _flight(result):
    """The plan flown, once: kept on the result for every later table, figure and file."""
    if result.flight is None:
        result.flight = fly_plan(result.problem, result.times, result.dv)
    return result.flight


def _states_at_impulses(result):
    """Chaser states just before each burn (km, km/s)."""
    return _flight(result).before


def chaser_history(result: RendezvousResult):
    """Times (M,) over [0, t_N] and the states (M, 6) of chaser and target, burns applied at their times,
    flown in the problem's dynamics."""
    flight = _flight(result)
    ts = np.concatenate([t for t, _ in flight.arcs])
    return ts, np.concatenate([x for _, x in flight.arcs]), np.concatenate([x for _, x in flight.target_arcs])


def write_report(result: RendezvousResult, out: str | Path) -> Path:
    """report.html: the interactive 3D view, ground track, histories and impulse table of the plan."""
    from ..plot.viewer import Burn, write_report_html

    p = result.problem
    rows = impulse_table(result)
    rtn = rtn_components(_states_at_impulses(result), result.dv)
    burns, table = [], []
    for r, d, x in zip(rows, rtn, _states_at_impulses(result)):
        table.append({"t_s": r["t_s"], "impulse": r["impulse"], "t (s)": f"{r['t_s']:.1f}",
                      "|dv| (km/s)": f"{r['dv_km_s']:.5f}", "R (km/s)": f"{d[0]:.5f}", "T (km/s)": f"{d[1]:.5f}",
                      "N (km/s)": f"{d[2]:.5f}", "alt (km)": f"{r['alt_km']:.1f}", "lat (deg)": f"{r['lat_deg']:.3f}",
                      "lon (deg)": f"{r['lon_deg']:.3f}"})
        if r["removed"]:  # no marker, and said so in the table
            table[-1].update({"|dv| (km/s)": "removed", "R (km/s)": "", "T (km/s)": "", "N (km/s)": ""})
            continue
        burns.append(Burn(r["t_s"], x[:3], np.asarray(r["dv_vector_km_s"]),
                          f"impulse {r['impulse']}<br>t = {r['t_s']:.1f} s<br>|dv| = {r['dv_km_s']:.4f} km/s<br>"
                          f"RTN = ({d[0]:.4f}, {d[1]:.4f}, {d[2]:.4f}) km/s<br>altitude {r['alt_km']:.1f} km<br>"
                          f"lat {r['lat_deg']:.3f} deg, lon {r['lon_deg']:.3f} deg"))
    verdict = "feasible" if result.feasible else "NOT feasible"
    v = result.verification
    return write_report_html(
        Path(out) / "report.html", title=f"{p.name}: {len(result.times)}-impulse rendezvous",
        summary=f"total dv {result.total_dv:.4f} km/s, {verdict}; "
                + ("" if result.flown.all() else f"{_burns_flown(result)}; ")
                + f"dynamics {dynamics_name(p.dynamics)}; "
                f"epoch {p.epoch}; miss {v['position_error_km'] * 1e3:.3g} m at t = {result.times[-1]:.0f} s",
        epoch=p.epoch, central=p.central,
        tracks=_tracks(result),
        burns=burns, table_rows=table,
        orbits=[("initial orbit", _one_orbit(p.chaser_state0, p.central.mu)),
                ("target orbit", _one_orbit(p.target_state0, p.central.mu))])


def _tracks(result):
    """The chaser (split at the burns) and the target as viewer tracks."""
    from ..plot.viewer import Track

    ts, chaser, target = chaser_history(result)
    keep = np.concatenate([[True], np.diff(ts) > 0])  # the arcs share their end points
    return [Track("chaser", ts[keep], chaser[keep], tuple(float(t) for t in result.times)),
            Track("target", ts[keep], target[keep])]


def write_animations(result: RendezvousResult, out: str | Path) -> list[Path]:
    """The 3D view and (for the Earth) the ground track as the spacecraft fly: MP4 with ffmpeg, else GIF."""
    from ..plot.animation import write_animations as animate

    p = result.problem
    return animate(out, _tracks(result), p.central, p.epoch, title=p.name, burns=result.times)


def _one_orbit(state, mu):
    state = np.asarray(state, float)
    a = 1.0 / (2.0 / np.linalg.norm(state[:3]) - state[3:] @ state[3:] / mu)  # vis-viva
    T = float(period(a, mu))
    ts = np.linspace(0, T if np.isfinite(T) else 86400.0, SAMPLES_PER_ARC)
    # the arguments typed as fly_plan's, so that the same compiled program serves
    return np.asarray(kepler_samples(state, np.float64(0.0), ts, mu))


def figures(result: RendezvousResult, out: str | Path) -> list[Path]:
    """The paper's Figs. 11-15 as PNG files in `out`."""
    import matplotlib.pyplot as plt

    from .. import plot

    out = Path(out)
    p, mu = result.problem, result.problem.central.mu
    ts, chaser, target = chaser_history(result)
    flown = result.flown  # removed burns get no marker
    burns = _states_at_impulses(result)[flown]
    paths = []
    labels = [f"{k + 1}" for k in np.flatnonzero(flown)]
    # the transfer first, the two orbits dashed over it: the chaser's first coast follows its initial orbit
    fig = plot.plot_orbit_3d([chaser, _one_orbit(p.chaser_state0, mu), _one_orbit(p.target_state0, mu)],
                             p.central, labels=["transfer", "initial (chaser) orbit", "final (target) orbit"],
                             linestyles=["-", "--", "--"], points=burns[:, :3], point_labels=labels, points_label="impulses",
                             title=f"{p.name} ({dynamics_name(p.dynamics)}): total dv {result.total_dv:.3f} km/s",
                             path=out / "fig11_transfer_3d.png")
    paths.append(out / "fig11_transfer_3d.png")
    plt.close(fig)
    fig = plot.plot_element_history(ts, np.asarray(rv_to_coe(chaser, mu)), title="Chaser osculating elements (GCRF)",
                                    path=out / "fig12_chaser_elements.png")
    paths.append(out / "fig12_chaser_elements.png")
    plt.close(fig)
    fig = plot.plot_state_history(ts, [chaser, target], labels=("chaser", "target"),
                                  title="Position and velocity of chaser and target (GCRF)",
                                  path=out / "fig13_14_states.png")
    paths.append(out / "fig13_14_states.png")
    plt.close(fig)
    if p.central.name == "earth":
        tracks = [[np.asarray(a) for a in geodetic(s, p.epoch, ts)] for s in (chaser, target)]
        rows = [r for r in impulse_table(result) if not r["removed"]]
        fig = plot.plot_ground_track([t[0] for t in tracks], [t[1] for t in tracks], labels=["chaser", "target"],
                                     markers=[[r["lat_deg"], r["lon_deg"]] for r in rows],
                                     marker_sizes=[r["dv_km_s"] for r in rows], marker_labels=labels,
                                     title="Ground tracks of chaser and target, with the impulses",
                                     path=out / "fig15_ground_track.png")
        paths.append(out / "fig15_ground_track.png")
        plt.close(fig)
    return paths
