"""Force models: pure acceleration terms `a(t, state) -> (..., 3)` composed by `ForceModel`.

Every term works on states of any leading shape, so one call serves a whole population. Terms built in
so far: the central body's point mass, its zonal harmonics J2..J6 (about the inertial z axis, see
`zonal_acceleration`), and the Schwarzschild relativistic correction. A user's own term is any
function `term(t, state) -> acceleration (km/s^2)` passed in `extra`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable

import jax
import jax.numpy as jnp

from .._array import f64, norm
from ..constants import EARTH, Body, body as lookup_body
from ..earth_rotation import EarthRotation
from ..frames import itrf_to_geodetic
from ..time import DEFAULT_EPOCH, julian_centuries, parse_epoch, utc_to_tt
from . import geopotential
from .ephemeris import PLANETS, BodyTable, analytic_moon, analytic_sun, third_body_acceleration
from .nongravitational import (Drag, SolarRadiationPressure, drag_acceleration, exponential_density,
                               harris_priester_density, srp_acceleration)

C_KM_S = 299792.458  # speed of light (SI definition)


def point_mass_acceleration(state, mu):
    r = state[..., :3]
    rn = norm(r, keepdims=True)
    return -mu * r / rn**3


def legendre(n_max, x):
    """Legendre polynomials P_0..P_n_max at x by Bonnet's recursion."""
    p = [jnp.ones_like(x), x]
    for n in range(1, n_max):
        p.append(((2 * n + 1) * x * p[n] - n * p[n - 1]) / (n + 1))
    return p


def zonal_potential(r, mu, radius, zonal):
    """Non-spherical part of the potential, -mu/r * sum_n J_n (R/r)^n P_n(z/r), n = 2.. (km^2/s^2)."""
    rn = norm(r)
    p = legendre(len(zonal) + 1, r[..., 2] / rn)
    total = 0.0
    for n, jn in enumerate(zonal, start=2):
        total = total + jn * (radius / rn) ** n * p[n]
    return -mu / rn * total


def zonal_acceleration(state, mu, radius, zonal):
    """Acceleration of the zonal terms J2.. as the exact gradient of `zonal_potential`.

    The body's pole is taken along the inertial z axis: for the Earth in GCRF that ignores precession of
    the pole (about 0.14 deg in 2025), a 1e-3 relative effect on the J2 acceleration; the precise
    Earth-fixed field comes with the full geopotential."""
    r = state[..., :3]
    if len(zonal) == 1:  # J2 alone in closed form (Vallado eq. 8-30): the same gradient, a fifth of the work
        inv_r2 = 1.0 / jnp.sum(r * r, -1, keepdims=True)
        k = 1.5 * zonal[0] * radius * radius * inv_r2
        z2 = r[..., 2:3] ** 2 * inv_r2
        g = -mu * jnp.sqrt(inv_r2) * inv_r2 * k
        return jnp.concatenate([g * (1.0 - 5.0 * z2) * r[..., :2], g * (3.0 - 5.0 * z2) * r[..., 2:]], axis=-1)
    grad = jax.grad(lambda x: jnp.sum(zonal_potential(x, mu, radius, zonal)))
    # U = mu/r + zonal_potential; acceleration = grad U, and grad of a sum over lanes is per lane
    return grad(r)


def relativity_acceleration(state, mu):
    """Schwarzschild correction (IERS Conventions 2010, eq. 10.12, beta = gamma = 1)."""
    r, v = state[..., :3], state[..., 3:]
    rn = norm(r, keepdims=True)
    v2 = jnp.sum(v * v, -1, keepdims=True)
    rv = jnp.sum(r * v, -1, keepdims=True)
    return mu / (C_KM_S**2 * rn**3) * ((4.0 * mu / rn - v2) * r + 4.0 * rv * v)


_ZONAL_NAMES = {f"J{n}": n for n in range(2, 7)}

# Physical parameters that may be traced (differentiated, or varied per lane) instead of fixed in the model
PARAMETER_NAMES = ("cd_area_over_mass_m2_kg", "cr_area_over_mass_m2_kg")


@dataclass(frozen=True)
class ForceModel:
    """The accelerations acting on a spacecraft, as a sum of pure terms.

    central: the central body (a `Body` or its name); epoch: UTC epoch of t = 0 (ISO string);
    gravity: None (point mass), "J2".."J6" (zonal terms up to that degree, from `central.zonal`, about
    the inertial z axis), or (degree, order) up to (70, 70): the EIGEN-6S field in the precise ITRF
    (its own mu and radius; Earth orientation tables over `table_span_days` around the epoch);
    relativity: add the Schwarzschild term; extra: user terms `f(t, state) -> (..., 3)` km/s^2.
    third_bodies: any of "sun", "moon" and the planets "mercury".."neptune" (their systems' barycentres,
    DE421 only), with the indirect term, positions from `ephemeris`; drag: a `Drag`
    (Harris-Priester or exponential density, co-rotating atmosphere); srp: a `SolarRadiationPressure`
    (conical shadow). Frozen and hashable. A model is a pytree: its tables (gravity coefficients at its
    epoch, Earth rotation, ephemerides, the epoch's TT) are its leaves, built once when it is made, and
    everything else is static, so that models that differ only in their epoch share compiled programs.
    """

    central: Body | str = EARTH
    epoch: str = DEFAULT_EPOCH
    gravity: str | tuple | None = None
    third_bodies: tuple = ()
    drag: object = None
    srp: object = None
    relativity: bool = False
    extra: tuple[Callable, ...] = field(default=())
    ephemeris: str = "de421"  # Sun/Moon positions: "de421" (JPL, tabulated) or "analytic" (low precision)
    table_span_days: tuple[float, float] = (-1.0, 30.0)  # Earth orientation and ephemeris tables

    def __post_init__(self):
        object.__setattr__(self, "central", lookup_body(self.central))
        object.__setattr__(self, "extra", tuple(self.extra))
        object.__setattr__(self, "third_bodies", tuple(self.third_bodies))
        if self.gravity is not None:
            if isinstance(self.gravity, str) and self.gravity.upper() in _ZONAL_NAMES:
                degree = _ZONAL_NAMES[self.gravity.upper()]
                if len(self.central.zonal) < degree - 1:
                    raise ValueError(f"gravity={self.gravity!r}: {self.central.name} has zonal terms only up to "
                                     f"J{len(self.central.zonal) + 1}")
            elif isinstance(self.gravity, tuple):
                self._build_geopotential()
            else:
                raise ValueError(f"gravity must be None, 'J2'..'J6' or (degree, order), got {self.gravity!r}")
        if self.drag is not None and not isinstance(self.drag, Drag):
            raise TypeError(f"drag must be a homa_jax.dynamics.Drag(cd_area_over_mass_m2_kg, ...), got {self.drag!r}")
        if self.srp is not None and not isinstance(self.srp, SolarRadiationPressure):
            raise TypeError(f"srp must be a homa_jax.dynamics.SolarRadiationPressure(cr_area_over_mass_m2_kg), "
                            f"got {self.srp!r}")
        if (self.drag is not None or self.srp is not None) and self.central.name != "earth":
            raise ValueError(f"drag and srp are modelled for the Earth, not {self.central.name}")
        if self.third_bodies or self._needs_sun:
            self._build_third_bodies()
        object.__setattr__(self, "_tt0", tuple(float(v) for v in utc_to_tt(*parse_epoch(self.epoch))))
        for term in self.extra:
            if not callable(term):
                raise TypeError(f"extra terms must be callables f(t, state) -> acceleration, got {term!r}")

    def _build_geopotential(self):
        """gravity=(degree, order): EIGEN-6S in the ITRF, which is turned by IAU 2006/2000A with IERS EOP
        (tables over `table_span_days` around the epoch, see homa_jax/earth_rotation.py)."""
        if self.central.name != "earth":
            raise ValueError(f"gravity=(degree, order) needs the Earth's field; the central body is {self.central.name}")
        if len(self.gravity) != 2 or not all(isinstance(k, int) and not isinstance(k, bool) for k in self.gravity):
            raise ValueError(f"gravity=(degree, order) must be two integers, got {self.gravity!r}")
        degree, order = self.gravity
        jd = parse_epoch(self.epoch)
        object.__setattr__(self, "_field", geopotential.eigen6s(degree, order, epoch_jd=sum(jd)))
        start, stop = self.table_span_days
        object.__setattr__(self, "_rotation", EarthRotation.build(jd, start * 86400.0, stop * 86400.0))

    @property
    def _needs_sun(self) -> bool:
        """SRP and Harris-Priester drag need the Sun's position even when it is not a third body."""
        return self.srp is not None or (self.drag is not None and self.drag.density == "harris-priester")

    def _build_third_bodies(self):
        unknown = [b for b in self.third_bodies if b not in ("sun", "moon") + PLANETS]
        if unknown:
            raise ValueError(f"third_bodies: {unknown} not available; choose from 'sun', 'moon', {', '.join(PLANETS)}")
        if self.central.name != "earth":
            raise ValueError(f"third_bodies need the Earth as central body, not {self.central.name}")
        if self.ephemeris not in ("de421", "analytic"):
            raise ValueError(f"ephemeris must be 'de421' or 'analytic', not {self.ephemeris!r}")
        planets = [b for b in self.third_bodies if b in PLANETS]
        if planets and self.ephemeris != "de421":
            raise ValueError(f"third_bodies {planets}: planets need ephemeris='de421' (the analytic series "
                             "cover the Sun and the Moon only)")
        if self.ephemeris == "de421":
            start, stop = self.table_span_days
            needed = set(self.third_bodies) | ({"sun"} if self._needs_sun else set())
            tables = {b: BodyTable.build(b, self.epoch, start * 86400.0, stop * 86400.0) for b in needed}
            object.__setattr__(self, "_bodies", tables)

    def body_position(self, name: str, t):
        """Geocentric GCRF position (km) of the Sun, the Moon or a planet at t seconds after the epoch."""
        if self.ephemeris == "de421":
            return self._bodies[name].position(t)
        return (analytic_sun if name == "sun" else analytic_moon)(julian_centuries(self._tt0, t))

    def check_params(self, params) -> dict:
        """The traced parameters `params` (a dict, or None) as a dict, refusing names the model cannot use.

        "cd_area_over_mass_m2_kg" replaces the drag's Cd A/m and "cr_area_over_mass_m2_kg" the SRP's Cr A/m;
        each value is a scalar or one value per lane, and gradients flow through it."""
        params = {} if params is None else params
        if not isinstance(params, dict):
            raise TypeError(f"params must be a dict of {PARAMETER_NAMES}, got {type(params).__name__}")
        unknown = sorted(set(params) - set(PARAMETER_NAMES))
        if unknown:
            raise ValueError(f"params: unknown names {unknown}; known: {list(PARAMETER_NAMES)}")
        if "cd_area_over_mass_m2_kg" in params and self.drag is None:
            raise ValueError("params: cd_area_over_mass_m2_kg given, but the model has no drag")
        if "cr_area_over_mass_m2_kg" in params and self.srp is None:
            raise ValueError("params: cr_area_over_mass_m2_kg given, but the model has no srp")
        return params

    def params_per_lane(self, params, lead_shape) -> dict:
        """The checked traced parameters, each broadcast to one value per lane (shape `lead_shape`)."""
        return {k: jnp.broadcast_to(f64(v), lead_shape) for k, v in self.check_params(params).items()}

    def drag_acceleration(self, t, state, cd_area_over_mass_m2_kg=None):
        r = state[..., :3]
        r_fixed = jnp.einsum("...ij,...j->...i", self._rotation.matrix(t), r) if isinstance(self.gravity, tuple) else r
        altitude = itrf_to_geodetic(r_fixed)[2]  # the ellipsoid is symmetric about the pole: any longitude will do
        if self.drag.density == "exponential":
            rho = exponential_density(altitude)
        else:
            rho = harris_priester_density(altitude, r, self.body_position("sun", t), self.drag.harris_priester_n)
        b = self.drag.cd_area_over_mass_m2_kg if cd_area_over_mass_m2_kg is None else cd_area_over_mass_m2_kg
        return drag_acceleration(state, rho, b, self.central.rotation_rate)

    @property
    def zonal_degree(self) -> int:
        return _ZONAL_NAMES[self.gravity.upper()] if isinstance(self.gravity, str) else 0

    def geopotential_acceleration(self, t, state):
        """Acceleration of the full field (central term included) in GCRF: R^T a_ITRF(R r)."""
        R = self._rotation.matrix(t)
        r_itrf = jnp.einsum("...ij,...j->...i", R, state[..., :3])
        return jnp.einsum("...ji,...j->...i", R, geopotential.acceleration(r_itrf, self._field))

    def acceleration(self, t, state, params=None):
        """Total acceleration (..., 3) in km/s^2 at time t (s from the epoch).

        params: traced values of the surface parameters (see `check_params`), e.g. to differentiate with
        respect to the ballistic coefficient or to give each lane of a batch its own."""
        state = f64(state)
        params = self.check_params(params)
        mu = self.central.mu
        if isinstance(self.gravity, tuple):
            acc = self.geopotential_acceleration(t, state)
        else:
            acc = point_mass_acceleration(state, mu)
        if self.zonal_degree:
            acc = acc + zonal_acceleration(state, mu, self.central.gravity_radius, self.central.zonal[: self.zonal_degree - 1])
        for name in self.third_bodies:
            acc = acc + third_body_acceleration(state[..., :3], self.body_position(name, t), lookup_body(name).mu)
        if self.drag is not None:
            acc = acc + self.drag_acceleration(t, state, params.get("cd_area_over_mass_m2_kg"))
        if self.srp is not None:
            acc = acc + srp_acceleration(state[..., :3], self.body_position("sun", t),
                                         params.get("cr_area_over_mass_m2_kg", self.srp.cr_area_over_mass_m2_kg),
                                         self.srp.shadow)
        if self.relativity:
            acc = acc + relativity_acceleration(state, mu)
        for term in self.extra:
            acc = acc + term(t, state)
        return acc

    def vector_field(self, t, y, args=None):
        """diffrax-style vector field dy/dt = [v, a] for states (..., 6); args: the traced `params`."""
        return jnp.concatenate([y[..., 3:], self.acceleration(t, y, args)], axis=-1)


@lru_cache(maxsize=64)
def rows_acceleration(model: ForceModel):
    """For point mass + zonal models (time-independent, no tables): the acceleration as a function of the
    position's components, acc(x, y, z) -> (ax, ay, az), each of any shape (rows of a population). XLA's
    CPU code is about twice as fast on such contiguous rows as on (N, 3) slices. None for other models."""
    if model.third_bodies or model.drag is not None or model.srp is not None or model.extra or model.relativity \
            or isinstance(model.gravity, tuple):
        return None
    mu, radius = model.central.mu, model.central.gravity_radius
    zonal = model.central.zonal[: max(model.zonal_degree - 1, 0)]

    def potential(x, y, z):  # as zonal_potential, on separate components
        r = jnp.sqrt(x * x + y * y + z * z)
        p = legendre(len(zonal) + 1, z / r)
        total = sum(jn * (radius / r) ** n * p[n] for n, jn in enumerate(zonal, start=2))
        return jnp.sum(mu / r * (1.0 - total))

    grad = jax.grad(potential, argnums=(0, 1, 2))

    def acceleration(x, y, z):
        if len(zonal) > 1:
            return grad(x, y, z)
        # point mass or J2 in closed form (the gradient of the same potential)
        inv_r2 = 1.0 / (x * x + y * y + z * z)
        inv_r3 = jnp.sqrt(inv_r2) * inv_r2
        k = 1.5 * (zonal[0] if zonal else 0.0) * radius * radius * inv_r2
        z2 = z * z * inv_r2
        gxy = -mu * inv_r3 * (1.0 + k * (1.0 - 5.0 * z2))
        return gxy * x, gxy * y, -mu * inv_r3 * (1.0 + k * (3.0 - 5.0 * z2)) * z

    return acceleration


def rows_vector_field(acceleration):
    """The vector field f(t, y) on state rows y (6, ...) for an acceleration from `rows_acceleration`."""
    def field(t, y):
        return jnp.stack([y[3], y[4], y[5], *acceleration(y[0], y[1], y[2])])
    return field


_TABLES = ("_field", "_rotation", "_bodies", "_tt0")
_STATIC = tuple(f for f in ForceModel.__dataclass_fields__ if f != "epoch")


def _flatten(model: ForceModel):
    return tuple(getattr(model, name, None) for name in _TABLES), tuple(getattr(model, f) for f in _STATIC)


def _unflatten(static, tables) -> ForceModel:
    """A model around other tables (tracers under jit), without building them again; its epoch is known
    only through them."""
    model = object.__new__(ForceModel)
    for name, value in zip(_STATIC, static):
        object.__setattr__(model, name, value)
    object.__setattr__(model, "epoch", None)
    for name, value in zip(_TABLES, tables):
        if value is not None:
            object.__setattr__(model, name, value)
    return model


jax.tree_util.register_pytree_node(ForceModel, _flatten, _unflatten)
