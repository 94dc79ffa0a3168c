"""Celestial bodies and physical constants.

Units: km, s, rad. Every number cites its source. Any `Body` can be the central body of every
function in homa_jax (pass `body.mu`, or the body itself where a function takes one).
"""
from __future__ import annotations

from dataclasses import dataclass, field

SECONDS_PER_DAY = 86400.0
DAYS_PER_JULIAN_CENTURY = 36525.0
ARCSEC_RAD = 3.141592653589793 / 648000.0
MJD_ZERO_JD = 2400000.5  # Julian date of MJD 0
J2000_JD = 2451545.0  # TT Julian date of the J2000.0 epoch (IAU 1976 / IERS Conventions 2010)
AU_KM = 149597870.7  # IAU 2012 Resolution B2
SOLAR_PRESSURE_N_M2 = 4.56e-6  # solar radiation pressure at 1 AU (Montenbruck & Gill 2000, eq. 3.70)
# the Earth's mean rotation rate for TEME <-> PEF velocities (Vallado 2013, Sec. 3.7: nominal length of day)
EARTH_ROTATION_TEME_RAD_S = 7.292115146706979e-5


@dataclass(frozen=True)
class Body:
    """A celestial body.

    mu: gravitational parameter GM (km^3/s^2); radius: equatorial radius (km) of the reference
    ellipsoid; flattening: of that ellipsoid; zonal: unnormalised zonal harmonics (J2, J3, ...) of the
    gravity model, whose own reference radius is `zonal_radius` (km; None: `radius`); rotation_rate:
    sidereal rotation rate (rad/s).
    Frozen and hashable so that it can be a static argument under `jax.jit`.
    """

    name: str
    mu: float
    radius: float
    flattening: float = 0.0
    zonal: tuple[float, ...] = field(default=())
    rotation_rate: float = 0.0
    source: str = ""
    zonal_radius: float | None = None

    @property
    def gravity_radius(self) -> float:
        """Reference radius (km) of the zonal harmonics."""
        return self.radius if self.zonal_radius is None else self.zonal_radius

    def __repr__(self) -> str:  # short: bodies are printed in reports
        return f"Body({self.name!r}, mu={self.mu} km^3/s^2, radius={self.radius} km)"


EARTH = Body(
    "earth",
    mu=398600.4418,  # EGM96 / WGS-84 GM (NIMA TR8350.2, 3rd ed., Table 3.1)
    radius=6378.137,  # WGS-84 semi-major axis (NIMA TR8350.2, Table 3.1)
    flattening=1.0 / 298.257223563,  # WGS-84 (NIMA TR8350.2, Table 3.1)
    # EGM96 unnormalised zonal harmonics J2..J6 = -sqrt(2n+1) * Cbar_n0 (Lemoine et al. 1998,
    # NASA/TP-1998-206861; as tabulated in Vallado, Fundamentals of Astrodynamics, 4th ed., Table D-1).
    zonal=(1.08262668355e-3, -2.53265648533e-6, -1.61962159137e-6, -2.27296082869e-7, 5.40681239107e-7),
    rotation_rate=7.2921151467e-5,  # WGS-84 (NIMA TR8350.2, Table 3.1)
    source="WGS-84 / EGM96",
    zonal_radius=6378.1363,  # EGM96 reference radius (Lemoine et al. 1998), not the WGS-84 ellipsoid's
)

MOON = Body(
    "moon",
    mu=4902.800066,  # DE430 (Folkner et al. 2014, IPN Progress Report 42-196, Table 8)
    radius=1737.4,  # IAU WGCCRE 2015 mean radius (Archinal et al. 2018, Celest. Mech. 130:22)
    zonal=(2.0330e-4,),  # GRAIL GL0660B, J2 (Konopliv et al. 2013, JGR Planets 118), rounded
    zonal_radius=1738.0,  # GL0660B reference radius (same source)
    rotation_rate=2.6616995e-6,  # 2*pi / 27.321661 d sidereal month (synchronous rotation)
    source="DE430 / IAU WGCCRE 2015",
)

SUN = Body(
    "sun",
    mu=132712440041.9394,  # DE430 (Folkner et al. 2014, Table 8)
    radius=695700.0,  # IAU 2015 Resolution B3 nominal solar radius
    rotation_rate=2.8653290845e-6,  # Carrington rotation, 25.38 d sidereal (IAU WGCCRE 2015: 14.1844 deg/day)
    source="DE430 / IAU 2015 B3",
)

# Planets: GM of the planetary system from DE430 (Folkner et al. 2014, Table 8); equatorial radius
# from IAU WGCCRE 2015 (Archinal et al. 2018, Table 1); rotation from the same report's W-dot.
MERCURY = Body("mercury", mu=22031.78, radius=2440.53, rotation_rate=1.2400172589e-6, source="DE430 / WGCCRE 2015")
VENUS = Body("venus", mu=324858.592, radius=6051.8, rotation_rate=-2.9924e-7, source="DE430 / WGCCRE 2015")
MARS = Body(
    "mars",
    mu=42828.375214,
    radius=3396.19,
    flattening=0.00589,  # (3396.19 - 3376.20) / 3396.19, WGCCRE 2015
    zonal=(1.9566e-3,),  # MRO120D J2 (Konopliv et al. 2016, Icarus 274), rounded
    zonal_radius=3396.0,  # MRO120D reference radius (same source)
    rotation_rate=7.0882181e-5,  # 350.89198226 deg/day (WGCCRE 2015)
    source="DE430 / WGCCRE 2015",
)
JUPITER = Body("jupiter", mu=126712764.8, radius=71492.0, rotation_rate=1.7585323e-4, source="DE430 / WGCCRE 2015")
SATURN = Body("saturn", mu=37940585.2, radius=60268.0, rotation_rate=1.6378499e-4, source="DE430 / WGCCRE 2015")
URANUS = Body("uranus", mu=5794548.6, radius=25559.0, rotation_rate=-1.0123720e-4, source="DE430 / WGCCRE 2015")
NEPTUNE = Body("neptune", mu=6836527.10058, radius=24764.0, rotation_rate=1.0833825e-4, source="DE430 / WGCCRE 2015")

BODIES = {b.name: b for b in (SUN, MERCURY, VENUS, EARTH, MOON, MARS, JUPITER, SATURN, URANUS, NEPTUNE)}


def body(name_or_body: str | Body) -> Body:
    """Look a body up by name (case-insensitive); a `Body` is returned as it is."""
    if isinstance(name_or_body, Body):
        return name_or_body
    key = str(name_or_body).strip().lower()
    if key not in BODIES:
        raise ValueError(f"unknown body {name_or_body!r}; known bodies: {', '.join(sorted(BODIES))}")
    return BODIES[key]
