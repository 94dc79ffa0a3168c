"""Orbit analysis: every representation of one orbit, and its history over time (two-body or numerical)."""
from __future__ import annotations

import numpy as np

from .anomalies import flight_path_angle, true_to_eccentric, true_to_mean
from .constants import Body
from .dynamics import kepler
from .elements import period, rv_to_coe, rv_to_equinoctial


def describe(state, central: Body) -> dict:
    """State, classical (degrees) and equinoctial elements, period, apsides and energy of one orbit.

    Raises ValueError for a state with no orbit: non-finite, inside the central body, or without angular
    momentum (zero or purely radial velocity). "warnings" lists what is possible but worth a word (a
    perigee below the surface)."""
    state = np.asarray(state, float)
    if state.shape != (6,) or not np.all(np.isfinite(state)):
        raise ValueError(f"the state must be 6 finite numbers [x, y, z, vx, vy, vz] (km, km/s), got {state}")
    r = np.linalg.norm(state[:3])
    if r < central.radius:
        raise ValueError(f"the position is inside the {central.name}: |r| = {r:.1f} km < its radius "
                         f"{central.radius:.1f} km")
    if np.linalg.norm(np.cross(state[:3], state[3:])) <= 1e-12 * r * max(np.linalg.norm(state[3:]), 1e-300):
        raise ValueError("the state has no angular momentum (zero or purely radial velocity): a straight-line "
                         "fall or climb has no orbital elements")
    coe = np.asarray(rv_to_coe(state, central.mu))
    eq = np.asarray(rv_to_equinoctial(state, central.mu))
    a, e = coe[0], coe[1]
    out = {
        "central": central.name,
        "state_km_km_s": state.tolist(),
        "r_km": float(np.linalg.norm(state[:3])),
        "v_km_s": float(np.linalg.norm(state[3:])),
        "coe": {"a_km": a, "e": e, "i_deg": np.degrees(coe[2]), "raan_deg": np.degrees(coe[3]),
                "argp_deg": np.degrees(coe[4]), "nu_deg": np.degrees(coe[5])},
        "equinoctial": dict(zip(["p_km", "f", "g", "h", "k", "L_deg"], list(eq[:5]) + [np.degrees(eq[5])])),
        "energy_km2_s2": float(0.5 * state[3:] @ state[3:] - central.mu / np.linalg.norm(state[:3])),
        "flight_path_angle_deg": float(np.degrees(flight_path_angle(coe[5], e))),
        "warnings": [],
    }
    perigee = a * (1 - e) if e < 1 else -a * (e - 1)  # a < 0 for hyperbolas
    if perigee < central.radius:
        out["warnings"].append(f"the perigee radius {perigee:.1f} km is below the {central.name}'s surface "
                               f"({central.radius:.1f} km): this orbit meets the ground")
    if e < 1:
        out["period_s"] = float(period(a, central.mu))
        out["perigee_radius_km"] = a * (1 - e)
        out["apogee_radius_km"] = a * (1 + e)
        out["mean_anomaly_deg"] = float(np.degrees(np.mod(true_to_mean(coe[5], e), 2 * np.pi)))
        out["eccentric_anomaly_deg"] = float(np.degrees(np.mod(true_to_eccentric(coe[5], e), 2 * np.pi)))
    return {k: (float(v) if isinstance(v, np.floating) else v) for k, v in out.items()}


def two_body_history(state0, duration_s: float, n: int, central: Body):
    """Times (n,) and analytic two-body states (n, 6) over [0, duration_s]."""
    ts = np.linspace(0.0, duration_s, n)
    return ts, np.asarray(kepler(np.asarray(state0, float), ts, central.mu))


def format_report(info: dict) -> str:
    """Human-readable text of `describe`'s dictionary."""
    s = info["state_km_km_s"]
    c = info["coe"]
    q = info["equinoctial"]
    lines = [
        f"central body      {info['central']}",
        f"position (km)     [{s[0]:.4f}, {s[1]:.4f}, {s[2]:.4f}]   |r| = {info['r_km']:.4f} km",
        f"velocity (km/s)   [{s[3]:.6f}, {s[4]:.6f}, {s[5]:.6f}]   |v| = {info['v_km_s']:.6f} km/s",
        f"classical         a = {c['a_km']:.4f} km, e = {c['e']:.8f}, i = {c['i_deg']:.6f} deg, "
        f"RAAN = {c['raan_deg']:.6f} deg, argp = {c['argp_deg']:.6f} deg, nu = {c['nu_deg']:.6f} deg",
        f"equinoctial       p = {q['p_km']:.4f} km, f = {q['f']:.8f}, g = {q['g']:.8f}, h = {q['h']:.8f}, "
        f"k = {q['k']:.8f}, L = {q['L_deg']:.6f} deg",
        f"energy            {info['energy_km2_s2']:.6f} km^2/s^2, flight path angle {info['flight_path_angle_deg']:.6f} deg",
    ]
    if "period_s" in info:
        lines.append(f"period            {info['period_s']:.3f} s ({info['period_s'] / 3600:.5f} h), "
                     f"perigee radius {info['perigee_radius_km']:.3f} km, apogee radius {info['apogee_radius_km']:.3f} km")
        lines.append(f"anomalies         mean {info['mean_anomaly_deg']:.6f} deg, eccentric "
                     f"{info['eccentric_anomaly_deg']:.6f} deg")
    return "\n".join(lines)
