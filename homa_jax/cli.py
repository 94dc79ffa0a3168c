"""The `homa` command line: `homa rendezvous` (the main job), `homa orbit`; see `homa --help`."""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from .optimize.run import SEARCH_DEFAULTS
from .time import DEFAULT_EPOCH

DEFAULT_CASE = "homa-sec5.1"


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("homa_jax")  # without importing jax
    except PackageNotFoundError:
        return "unknown (not installed)"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="homa", description="homa_jax: orbit propagation, analysis and rendezvous "
                                "design (a JAX rebuild of the HOMA toolbox).")
    p.add_argument("--version", action="version", version=f"homa_jax {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    o = sub.add_parser("orbit", help="convert and propagate one orbit, print every representation, write figures",
                       description="Give the orbit as a named case, classical elements or a state vector "
                                   f"(default: the case {DEFAULT_CASE!r}, the HOMA paper's Sec. 5.1).")
    g = o.add_mutually_exclusive_group()
    g.add_argument("--case", help="a named orbit (see --list-cases)")
    g.add_argument("--coe", nargs=6, type=float, metavar=("A_KM", "E", "I_DEG", "RAAN_DEG", "ARGP_DEG", "NU_DEG"),
                   help="classical elements, km and degrees")
    g.add_argument("--state", nargs=6, type=float, metavar=("X", "Y", "Z", "VX", "VY", "VZ"),
                   help="inertial state, km and km/s")
    g.add_argument("--tle", metavar="FILE", help="a TLE or OMM file; propagated with SGP4 (see --satellite)")
    o.add_argument("--satellite", help="name or catalogue number in the --tle file (default: the first)")
    o.add_argument("--list-cases", action="store_true", help="list the named orbits (built-in and saved) and exit")
    o.add_argument("--save-as", metavar="NAME", help="save this orbit to the user catalogue under NAME "
                   "($HOMA_JAX_ORBITS or ~/.config/homa_jax/orbits.json)")
    o.add_argument("--central", default=None, help="central body (default: earth, or the case's)")
    o.add_argument("--epoch", default=None, help=f"UTC epoch, ISO 8601 (default {DEFAULT_EPOCH} or the case's)")
    o.add_argument("--revs", type=float, default=1.0, help="revolutions to propagate (ellipses; default 1)")
    o.add_argument("--duration", type=float, default=None, help="propagation span in seconds (overrides --revs)")
    o.add_argument("--points", type=int, default=721, help="output samples (default 721)")
    o.add_argument("--out", default="out/orbit", help="folder for the figures and report (default out/orbit)")
    o.add_argument("--oem-format", choices=("kvn", "xml"), default="kvn",
                   help="CCSDS OEM encoding: kvn writes orbit.oem, xml writes orbit.oem.xml (default kvn)")
    o.add_argument("--no-figures", action="store_true", help="print the report only")
    o.add_argument("--animate", action="store_true", help="also write animations of the 3D view and the ground "
                   "track (MP4 with ffmpeg, else GIF)")

    r = sub.add_parser("rendezvous", help="optimise a multi-impulse rendezvous (default: the HOMA paper's Table 1)",
                       description="Evolutionary search over impulse plans, gradient refinement, SLSQP with the "
                                   "limits as constraints, verification. With no scenario file it runs the HOMA "
                                   "paper's Table 1 case: 8 impulses, "
                                   "impulse limit 1 km/s, final time <= 131,700 s. Writes plan.json, plan.csv, "
                                   "report.html, Figs. 11-15, CCSDS chaser.oem, target.oem, maneuvers.opm and a "
                                   "checkpoint to --out.")
    r.add_argument("scenario", nargs="?", help="scenario TOML file (see examples/rendezvous_scenario.toml)")
    r.add_argument("--out", default="out/rendezvous", help="output folder (default out/rendezvous)")
    r.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.npz")
    r.add_argument("--population", type=int,
                   help=f"candidates per generation (default {SEARCH_DEFAULTS.population})")
    r.add_argument("--generations", type=int,
                   help=f"generations of differential evolution (default {SEARCH_DEFAULTS.generations})")
    r.add_argument("--seed", type=int, help=f"random seed (default {SEARCH_DEFAULTS.seed})")
    r.add_argument("--refine-steps", type=int,
                   help=f"Adam steps of gradient refinement (default {SEARCH_DEFAULTS.refine_steps})")
    r.add_argument("--dynamics", choices=("two-body", "j2", "full"),
                   help="force model the plan is optimised and verified in (default: the scenario's [dynamics] table, "
                        "else two-body); full = 20x20 gravity, Sun, Moon, drag and SRP")
    r.add_argument("--model-steps", type=int,
                   help=f"Adam steps of the perturbed stage (default {SEARCH_DEFAULTS.model_steps})")
    r.add_argument("--oem-format", choices=("kvn", "xml"), default="kvn",
                   help="CCSDS OEM encoding: kvn writes chaser.oem and target.oem, xml chaser.oem.xml and "
                        "target.oem.xml (default kvn)")
    r.add_argument("--no-figures", action="store_true", help="write the plan only")
    r.add_argument("--animate", action="store_true", help="also write animations of the 3D view and the ground "
                   "track (MP4 with ffmpeg, else GIF)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    v = sub.add_parser("view", help="write the interactive report.html of a rendezvous or orbit result",
                       description="Writes report.html (3D view with a time slider, ground track, histories, "
                                   "impulse table; self-contained, works offline) next to the result.")
    v.add_argument("path", help="an output folder of homa rendezvous or homa orbit, a plan.json or an OEM file")
    v.add_argument("--open", action="store_true", help="open the report in the web browser")
    return p


def _fail(msg: str) -> int:
    print(f"homa: error: {msg}", file=sys.stderr)
    return 2


def _orbit_from_args(args):
    """(label, description, central, epoch, state0, TLE lines or None) of the orbit `homa orbit` was given."""
    import homa_jax as hj
    from homa_jax.cases import Case, get_case

    if args.tle is not None:
        sats = hj.sgp4.load(args.tle)
        sats = sats.find(args.satellite) if args.satellite else sats[0]
        tle = sats.tles[0]
        lines = tle.lines or tle.to_lines()
        case = Case("tle", None, tle.name or f"satellite {tle.satnum}", tle=lines)
        label = f"{tle.satnum} {tle.name}".strip() + " (SGP4)"
        return label, case.description, hj.EARTH, case.epoch, case.state(), lines
    if args.coe is not None:
        coe = np.array(args.coe, float)
        coe[2:] = np.radians(coe[2:])
        central = hj.constants.body(args.central or "earth")
        state0 = np.asarray(hj.coe_to_rv(hj.validate_coe(coe, "--coe"), central.mu))
        return "user elements", "", central, DEFAULT_EPOCH, state0, None
    if args.state is not None:
        state0 = np.array(args.state, float)
        if not np.all(np.isfinite(state0)) or np.linalg.norm(state0[:3]) == 0:
            raise ValueError("--state must be finite with a non-zero position")
        return "user state", "", hj.constants.body(args.central or "earth"), DEFAULT_EPOCH, state0, None
    case = get_case(args.case or DEFAULT_CASE)
    central = hj.constants.body(args.central or case.central)
    return f"{case.name}: {case.description}", case.description, central, case.epoch, case.state(), case.tle


def cmd_orbit(args) -> int:
    import homa_jax as hj
    from homa_jax.analysis import describe, format_report, two_body_history
    from homa_jax.cases import Case, all_cases, save_case

    if args.list_cases:
        for c in all_cases().values():
            print(f"{c.name:24s} {c.description}")
        return 0
    label, description, central, epoch, state0, tle_lines = _orbit_from_args(args)
    if tle_lines is None:
        epoch = args.epoch or epoch
    elif args.epoch:
        return _fail("a TLE orbit starts at its own epoch; --epoch does not apply")
    hj.time.parse_epoch(epoch)  # clear error on a bad epoch before any work
    if args.save_as:
        if tle_lines is not None:
            saved = Case(args.save_as, None, description, tle=tle_lines)
        else:
            coe = np.asarray(hj.rv_to_coe(state0, central.mu))
            saved = Case(args.save_as, (coe[0], coe[1], *np.degrees(coe[2:])), f"saved from {label}",
                         central=central.name, epoch=epoch)
        print(f"saved {args.save_as!r} to {save_case(saved)}")
    info = describe(state0, central)
    print(f"# {label}  (epoch {epoch})")
    if tle_lines is not None:
        t = hj.sgp4.load(*tle_lines).tles[0]
        print(f"# TLE mean elements (SGP4 theory, TEME): i = {t.inclination_deg:.4f} deg, RAAN = {t.raan_deg:.4f} "
              f"deg, e = {t.eccentricity:.7f}, argp = {t.argp_deg:.4f} deg, M = {t.mean_anomaly_deg:.4f} deg, "
              f"n = {t.mean_motion_rev_day:.8f} rev/day")
        print("# below: the osculating state and elements in GCRF from SGP4 at the TLE epoch (not the mean elements)")
    print(format_report(info))
    for warning in info["warnings"]:
        print(f"homa: warning: {warning}", file=sys.stderr)
    if args.duration is not None:
        duration = args.duration
    elif "period_s" in info:
        duration = args.revs * info["period_s"]
    else:
        duration = 4.0 * info["r_km"] / info["v_km_s"]  # open orbit: a few r/v time constants
    if not duration > 0:
        return _fail("the propagation span must be positive (--duration or --revs)")
    if args.points < 2:
        return _fail("--points must be at least 2")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "orbit.json").write_text(json.dumps({"label": label, "epoch": epoch, **info}, indent=2))
    if tle_lines is None:
        ts, traj = two_body_history(state0, duration, args.points, central)
    else:  # SGP4 (osculating states in GCRF), as the HOMA paper's Figs. 16-21
        ts = np.linspace(0.0, duration, args.points)
        traj = hj.sgp4.states(hj.sgp4.load(*tle_lines), ts / 60.0, frame="gcrf")[0]
    oem = hj.ccsds.write_oem(out / f"orbit.{hj.ccsds.OEM_SUFFIX[args.oem_format]}", epoch, ts, traj, object_name=label,
                             center=central.name, format=args.oem_format,
                       comments=[f"{'SGP4, osculating' if tle_lines else 'two-body'}; written by homa_jax"])
    if args.no_figures:
        print(f"wrote {out}/orbit.json and {oem}")
        return 0
    import matplotlib.pyplot as plt

    from homa_jax import plot

    coe_hist = np.asarray(hj.rv_to_coe(traj, central.mu))
    written = [plot.plot_orbit_3d(traj, central, labels=[label], points=traj[:1], point_labels=["t0"],
                                  path=out / "orbit_3d.png"),
               plot.plot_state_history(ts, traj, path=out / "state_history.png"),
               plot.plot_element_history(ts, coe_hist, path=out / "element_history.png")]
    if central.name == "earth":
        lat, lon, _ = hj.geodetic(traj, epoch, ts)
        written.append(plot.plot_ground_track(np.asarray(lat), np.asarray(lon), title=f"Ground track: {label}",
                                              path=out / "ground_track.png"))
    if info["coe"]["e"] < 1:
        e = info["coe"]["e"]
        nu = coe_hist[:, 5]
        written.append(plot.plot_anomalies(ts, hj.true_to_mean(nu, e), hj.true_to_eccentric(nu, e), nu,
                                           hj.flight_path_angle(nu, e), path=out / "anomalies.png"))
    for fig in written:
        plt.close(fig)
    from homa_jax.plot.viewer import write_orbit_report

    write_orbit_report(out / "report.html", label, epoch, central, ts, traj)
    print(f"wrote {out}/orbit.json, {oem}, {out}/report.html and {len(written)} figures to {out}/")
    if args.animate:
        from homa_jax.plot.animation import write_animations
        from homa_jax.plot.viewer import Track

        movies = write_animations(out, [Track("satellite", ts, np.asarray(traj))], central, epoch, title=label)
        print(f"wrote {', '.join(str(m) for m in movies)}")
    return 0


def _enable_compilation_cache():
    """Keep compiled XLA programs, and the optimiser's traced ones, between runs of the command line."""
    import os

    import jax

    path = os.environ.get("HOMA_JAX_CACHE", str(Path.home() / ".cache" / "homa_jax" / "xla"))
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", path)
        # every program, the small ones too: loading one from disk is faster than compiling it again
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    except Exception:  # a read-only home: run without the cache
        pass


def cmd_rendezvous(args) -> int:
    _enable_compilation_cache()
    from homa_jax.optimize import rendezvous
    from homa_jax.optimize.report import (figures, format_table, write_animations, write_ephemerides, write_plan,
                                          write_report)
    from homa_jax.optimize.scenario import load_scenario

    from homa_jax.optimize.plan import dynamics_name

    problem, opt = load_scenario(args.scenario, dynamics=args.dynamics)
    for name in ("population", "generations", "seed", "refine_steps", "model_steps"):
        if getattr(args, name) is not None:
            opt[name] = getattr(args, name)
    for name in ("population", "generations", "refine_steps", "model_steps"):
        if opt[name] < 0:
            return _fail(f"--{name.replace('_', '-')} must be non-negative")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"# {problem.name}: {problem.impulses} impulses, limit {problem.dv_max_km_s} km/s each, "
          f"final time <= {problem.horizon_s:.0f} s, radius >= {problem.r_min_km:.1f} km after the first burn, "
          f"dynamics: {dynamics_name(problem.dynamics)}")
    print(f"# population {opt['population']}, {opt['generations']} generations, seed {opt['seed']}, "
          f"lower bound on total dv {problem.lower_bound_dv():.3f} km/s")
    result = rendezvous(problem, **opt, checkpoint=out / "checkpoint.npz", resume=args.resume, progress=not args.quiet)
    v = result.verification
    print(format_table(result))
    if result.stage:
        st = result.stage
        print(f"perturbed stage: the two-body plan ({st['two_body_total_dv_km_s']:.4f} km/s) misses by "
              f"{st['two_body_miss_in_model_km']:.1f} km in this model; refined by gradients in "
              f"{st['gradient_dynamics']} and shot to the target in this model, {st['seconds']:.1f} s after "
              f"{st['compile_s']:.1f} s of compilation, {st['rk8_steps_per_plan']} RK8 steps per plan")
    flown = "kepler" if v["dynamics"] == "two-body" else f"{v['dynamics']}, adaptive Dopri8 at rtol 1e-12"
    print(f"verification (impulses applied, flown with {flown}): miss {v['position_error_km'] * 1e3:.3g} m, "
          f"{v['velocity_error_km_s'] * 1e6:.3g} mm/s; max impulse {v['max_impulse_km_s']:.6f} km/s; "
          f"min radius {v['min_radius_km']:.1f} km at t = {v['min_radius_t_s']:.0f} s; {'FEASIBLE' if result.feasible else 'NOT FEASIBLE'}")
    print(f"{result.evaluations:,} evaluations in {result.seconds:.1f} s (compilation included)")
    j, c = write_plan(result, out)
    written = [j, c, *write_ephemerides(result, out, oem_format=args.oem_format)]
    if not args.no_figures:
        written += [write_report(result, out), *figures(result, out)]
    if args.animate:
        written += write_animations(result, out)
    print(f"wrote {', '.join(str(w) for w in written)}")
    return 0 if result.feasible else 1


def cmd_view(args) -> int:
    """report.html for a rendezvous folder (plan.json), an orbit folder (orbit.oem, orbit.oem.xml) or such a file."""
    path = Path(args.path)
    if path.is_dir():
        found = [path / name for name in ("plan.json", "orbit.oem", "orbit.oem.xml") if (path / name).exists()]
        if not found:
            return _fail(f"{path} holds neither plan.json (homa rendezvous) nor orbit.oem or orbit.oem.xml (homa orbit)")
        path = found[0]
    elif not path.exists():
        return _fail(f"no such file or folder: {path}")
    if path.suffix == ".json":
        from homa_jax.optimize.report import read_plan, write_report

        result = read_plan(path)
        report = write_report(result, path.parent)
        print(f"{result.problem.name}: total dv {result.total_dv:.4f} km/s, "
              f"{'feasible' if result.feasible else 'NOT feasible'} when flown again")
    else:
        import homa_jax as hj
        from homa_jax.plot.viewer import write_orbit_report

        oem = hj.ccsds.read_oem(path)
        meta = oem.segments[0].metadata
        if meta["REF_FRAME"] != "GCRF":
            return _fail(f"{path}: the viewer draws GCRF states; this file is in {meta['REF_FRAME']}")
        report = write_orbit_report(path.with_name("report.html"), meta["OBJECT_NAME"], oem.epoch,
                                    hj.constants.body(meta["CENTER_NAME"].lower()), oem.t_s, oem.states)
    print(f"wrote {report}")
    if args.open:
        import webbrowser

        webbrowser.open(report.resolve().as_uri())
    return 0


def main(argv=None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        if args.command == "orbit":
            return cmd_orbit(args)
        if args.command == "rendezvous":
            return cmd_rendezvous(args)
        if args.command == "view":
            return cmd_view(args)
    except (ValueError, TypeError, NotImplementedError, FileNotFoundError, RuntimeError) as exc:
        return _fail(str(exc))
    except KeyError as exc:
        return _fail(exc.args[0])
    except KeyboardInterrupt:
        print("homa: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like: stop quietly
        sys.stderr = open(os.devnull, "w")
        return 0
    parser.error(f"unknown command {args.command!r}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
