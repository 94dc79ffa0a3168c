"""Named orbits: the HOMA paper's examples and common mission orbits, usable by name everywhere.

Each case gives classical elements in km and degrees ([a, e, i, raan, argp, nu]), a central body and an
epoch. `get_case(name)` returns a `Case`; `Case.state()` its inertial state (km, km/s).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .constants import EARTH, body as lookup_body
from .elements import coe_to_rv, validate_coe

# Geosynchronous radius from the WGS-84 rotation rate: a = (mu / omega^2)^(1/3)
GEO_A_KM = (EARTH.mu / EARTH.rotation_rate**2) ** (1.0 / 3.0)


@dataclass(frozen=True)
class Case:
    name: str
    coe_deg: tuple[float, float, float, float, float, float]
    description: str
    central: str = "earth"
    epoch: str = "2024-01-01T00:00:00Z"

    def coe(self) -> np.ndarray:
        """Elements [a, e, i, raan, argp, nu] in km and radians."""
        c = np.array(self.coe_deg, dtype=float)
        c[2:] = np.radians(c[2:])
        return c

    def state(self):
        return coe_to_rv(validate_coe(self.coe(), f"case {self.name!r}"), lookup_body(self.central).mu)


CASES = {c.name: c for c in [
    Case("homa-sec5.1", (14000.0, 0.5, 60.0, 80.0, 10.0, 170.0), "HOMA paper Sec. 5.1 orbit analysis"),
    Case("homa-fig7", ((7000.0 + 40000.0) / 2, (40000.0 - 7000.0) / (40000.0 + 7000.0), 30.0, 0.0, 0.0, 0.0),
         "HOMA paper Fig. 7 ballistic view, rp = 7000 km, ra = 40000 km (i, angles not given: 30, 0, 0, 0)"),
    Case("homa-fig8", (20000.0, 0.7, 30.0, 0.0, 0.0, 0.0), "HOMA paper Fig. 8 anomalies, e = 0.7 (a not given)"),
    Case("homa-fig9", (28000.0, 0.3, 60.0, 30.0, 190.0, 0.0), "HOMA paper Fig. 9 ground track (5 days)"),
    Case("homa-hpop", (19000.0, 0.45, 65.0, 5.0, 25.0, 0.0), "HOMA paper Table 4 HPOP validation, at perigee"),
    Case("homa-chaser", (7000.0, 0.0, 60.0, 0.0, 205.0, 3.0), "HOMA paper Table 1 rendezvous chaser"),
    Case("homa-target", (30000.0, 0.1, 0.0, 80.0, 225.0, 120.0), "HOMA paper Table 1 rendezvous target"),
    Case("iss", (6795.0, 0.0005, 51.64, 0.0, 0.0, 0.0), "ISS-like low Earth orbit, ~417 km"),
    Case("sso", (7078.0, 0.001, 98.19, 0.0, 90.0, 0.0), "Sun-synchronous, ~700 km"),
    Case("geo", (GEO_A_KM, 0.0, 0.0, 0.0, 0.0, 0.0), "Geostationary"),
    Case("geo-inclined", (GEO_A_KM, 0.0, 30.0, 0.0, 0.0, 0.0), "Geosynchronous, circular, inclined: figure eight"),
    Case("geo-teardrop", (GEO_A_KM, 0.1, 30.0, 0.0, 90.0, 0.0),
         "Geosynchronous, e = 0.1, i = 30, perigee at the highest latitude: teardrop"),
    Case("geo-slanted-eight", (GEO_A_KM, 0.1, 30.0, 0.0, 0.0, 0.0),
         "Geosynchronous, e = 0.1, i = 30, perigee at the node: slanted figure eight"),
    Case("molniya", (26554.0, 0.72, 63.4, 0.0, 270.0, 0.0), "Molniya, 12 h, apogee over the north"),
    Case("gps", (26560.0, 0.0, 55.0, 0.0, 0.0, 0.0), "GPS-like medium Earth orbit"),
]}


def get_case(name: str) -> Case:
    key = name.strip().lower()
    if key not in CASES:
        raise ValueError(f"unknown orbit case {name!r}; known cases: {', '.join(CASES)}")
    return CASES[key]
