"""Atmospheric drag and solar radiation pressure on a cannonball spacecraft (km, s, kg units inside).

Drag: a = -1/2 rho (Cd A / m) |v_rel| v_rel, v_rel = v - omega x r (atmosphere co-rotating with the Earth),
with rho from
  - "harris-priester": the modified Harris-Priester model (Montenbruck & Gill 2000, Sec. 3.5.2, Table 3.8
    for mean solar activity): exponential interpolation of the minimum and maximum densities in geodetic
    altitude, rho = rho_min + (rho_max - rho_min) cos^n(psi / 2), psi the angle from the apex of the
    diurnal bulge, which trails the Sun by 30 degrees in right ascension; zero above 1000 km; below the
    table's 100 km it goes on as Vallado's exponential model, scaled to meet the table at 100 km, so that
    a decaying orbit keeps feeling drag;
  - "exponential": the static exponential model of Vallado (2013, Table 8-4): rho = rho0 exp(-(h - h0)/H).
SRP: a = P (AU/d)^2 Cr (A/m) nu u, u the unit vector from the Sun, P = 4.56e-6 N/m^2 at 1 AU, nu the
fraction of the Sun's disc seen past the Earth (conical shadow with penumbra, Montenbruck & Gill 3.4.2;
continuous, so a propagation through an eclipse stays smooth).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib.resources import files

import jax.numpy as jnp
import numpy as np

from ..constants import AU_KM, EARTH, SOLAR_PRESSURE_N_M2, SUN

HP_LAG_RAD = np.radians(30.0)

# Vallado (2013), Table 8-4: base altitude (km), nominal density (kg/m^3), scale height (km)
_VALLADO_EXPONENTIAL = np.array([
    (0, 1.225, 7.249), (25, 3.899e-2, 6.349), (30, 1.774e-2, 6.682), (40, 3.972e-3, 7.554),
    (50, 1.057e-3, 8.382), (60, 3.206e-4, 7.714), (70, 8.770e-5, 6.549), (80, 1.905e-5, 5.799),
    (90, 3.396e-6, 5.382), (100, 5.297e-7, 5.877), (110, 9.661e-8, 7.263), (120, 2.438e-8, 9.473),
    (130, 8.484e-9, 12.636), (140, 3.845e-9, 16.149), (150, 2.070e-9, 22.523), (180, 5.464e-10, 29.740),
    (200, 2.789e-10, 37.105), (250, 7.248e-11, 45.546), (300, 2.418e-11, 53.628), (350, 9.518e-12, 53.298),
    (400, 3.725e-12, 58.515), (450, 1.585e-12, 60.828), (500, 6.967e-13, 63.822), (600, 1.454e-13, 71.835),
    (700, 3.614e-14, 88.667), (800, 1.170e-14, 124.64), (900, 5.245e-15, 181.05), (1000, 3.019e-15, 268.00),
])


@dataclass(frozen=True)
class Drag:
    """Cannonball drag: ballistic coefficient Cd A / m (m^2/kg) and the density model."""
    cd_area_over_mass_m2_kg: float
    density: str = "harris-priester"
    harris_priester_n: float = 4.0  # cos^n exponent: 2 for low, 6 for polar orbits (M&G); Orekit's default 4

    def __post_init__(self):
        if not self.cd_area_over_mass_m2_kg >= 0:
            raise ValueError(f"drag: Cd A/m must be >= 0 m^2/kg, got {self.cd_area_over_mass_m2_kg}")
        if self.density not in ("harris-priester", "exponential"):
            raise ValueError(f"drag: density must be 'harris-priester' or 'exponential', not {self.density!r}")


@dataclass(frozen=True)
class SolarRadiationPressure:
    """Cannonball SRP: Cr A / m (m^2/kg); shadow=False leaves the Earth's shadow out."""
    cr_area_over_mass_m2_kg: float
    shadow: bool = True

    def __post_init__(self):
        if not self.cr_area_over_mass_m2_kg >= 0:
            raise ValueError(f"srp: Cr A/m must be >= 0 m^2/kg, got {self.cr_area_over_mass_m2_kg}")


@lru_cache(maxsize=None)
def _hp_table():
    with (files("homa_jax.dynamics") / "data" / "harris_priester.npz").open("rb") as f:
        z = np.load(f)
        return z["altitude_km"], z["rho_min_kg_m3"], z["rho_max_kg_m3"]


def _log_interp(h, heights, rho):
    """Exponential interpolation of a density table in altitude (log-linear); zero outside it."""
    k = jnp.clip(jnp.searchsorted(jnp.asarray(heights), h, side="right") - 1, 0, len(heights) - 2)
    h0, h1 = jnp.asarray(heights)[k], jnp.asarray(heights)[k + 1]
    l0, l1 = jnp.log(jnp.asarray(rho)[k]), jnp.log(jnp.asarray(rho)[k + 1])
    inside = (h >= heights[0]) & (h <= heights[-1])
    return jnp.where(inside, jnp.exp(l0 + (l1 - l0) * (h - h0) / (h1 - h0)), 0.0)


def harris_priester_density(altitude_km, r_inertial, sun_inertial, n: float = 4.0):
    """Density (kg/m^3) at geodetic altitude (km) and inertial position, the Sun's inertial position given."""
    heights, rho_min, rho_max = _hp_table()
    lo, hi = _log_interp(altitude_km, heights, rho_min), _log_interp(altitude_km, heights, rho_max)
    c, s = np.cos(HP_LAG_RAD), np.sin(HP_LAG_RAD)
    sx, sy, sz = sun_inertial[..., 0], sun_inertial[..., 1], sun_inertial[..., 2]
    bulge = jnp.stack([c * sx - s * sy, s * sx + c * sy, sz], -1)  # the Sun turned 30 deg east about z
    cos_psi = jnp.sum(r_inertial * bulge, -1) / (jnp.linalg.norm(r_inertial, axis=-1) *
                                                 jnp.linalg.norm(bulge, axis=-1))
    cos_half_n = jnp.maximum(0.5 * (1.0 + cos_psi), 1e-12) ** (0.5 * n)
    below = rho_min[0] / _exponential_below(heights[0]) * exponential_density(altitude_km)
    return jnp.where(altitude_km < heights[0], below, lo + (hi - lo) * cos_half_n)


def _exponential_below(h: float) -> float:
    """Vallado's density just below h (NumPy): the band that ends at h (his bands do not quite meet)."""
    t = _VALLADO_EXPONENTIAL
    h0, rho0, scale = t[np.searchsorted(t[:, 0], h, side="left") - 1]
    return float(rho0 * np.exp(-(h - h0) / scale))


def exponential_density(altitude_km):
    """Vallado's exponential model (kg/m^3); altitudes above 1000 km use the last band."""
    t = _VALLADO_EXPONENTIAL
    k = jnp.clip(jnp.searchsorted(jnp.asarray(t[:, 0]), altitude_km, side="right") - 1, 0, len(t) - 1)
    return jnp.where(altitude_km >= 0, jnp.asarray(t[:, 1])[k] *
                     jnp.exp(-(altitude_km - jnp.asarray(t[:, 0])[k]) / jnp.asarray(t[:, 2])[k]), t[0, 1])


def drag_acceleration(state, density_kg_m3, cd_area_over_mass_m2_kg, omega_rad_s=EARTH.rotation_rate):
    """km/s^2: -1/2 rho B |v_rel| v_rel, with rho B in 1/m converted to 1/km."""
    r, v = state[..., :3], state[..., 3:]
    v_rel = v - jnp.cross(jnp.array([0.0, 0.0, omega_rad_s]), r)
    speed = jnp.linalg.norm(v_rel, axis=-1, keepdims=True)
    return -0.5 * (density_kg_m3 * jnp.asarray(cd_area_over_mass_m2_kg) * 1e3)[..., None] * speed * v_rel


def sunlit_fraction(r_sat, r_sun, occulting_radius_km=EARTH.radius):
    """Fraction of the Sun's disc visible from r_sat past a spherical Earth (conical shadow, penumbra)."""
    d = r_sun - r_sat
    dn = jnp.linalg.norm(d, axis=-1)
    rn = jnp.linalg.norm(r_sat, axis=-1)
    a = jnp.arcsin(jnp.clip(SUN.radius / dn, 0.0, 1.0))        # apparent radius of the Sun
    b = jnp.arcsin(jnp.clip(occulting_radius_km / rn, 0.0, 1.0))   # ... of the Earth
    c = jnp.arccos(jnp.clip(-jnp.sum(r_sat * d, -1) / (rn * dn), -1.0, 1.0))  # their separation
    partial = (c < a + b) & (c > jnp.abs(a - b))
    cs = jnp.where(partial, c, a + b)
    x = (cs * cs + a * a - b * b) / (2.0 * cs)
    y = jnp.sqrt(jnp.maximum(a * a - x * x, 0.0))
    area = a * a * jnp.arccos(jnp.clip(x / a, -1, 1)) + b * b * jnp.arccos(jnp.clip((cs - x) / b, -1, 1)) - cs * y
    nu = jnp.where(partial, 1.0 - area / (jnp.pi * a * a), jnp.where(c >= a + b, 1.0, jnp.where(b > a, 0.0,
                   1.0 - (b * b) / (a * a))))
    return nu


def srp_acceleration(r_sat, r_sun, cr_area_over_mass_m2_kg, shadow: bool = True):
    """km/s^2 away from the Sun: P (AU/d)^2 Cr A/m nu, with N/m^2 * m^2/kg = m/s^2 -> km/s^2."""
    d = r_sat - r_sun
    dn = jnp.linalg.norm(d, axis=-1, keepdims=True)
    scale = SOLAR_PRESSURE_N_M2 * (AU_KM / dn) ** 2 * jnp.asarray(cr_area_over_mass_m2_kg)[..., None] * 1e-3
    nu = sunlit_fraction(r_sat, r_sun)[..., None] if shadow else 1.0
    return scale * nu * d / dn
