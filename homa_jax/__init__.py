"""homa_jax: differentiable orbit propagation and trajectory optimisation in JAX.

Conventions, once for the whole package:
  - states are (..., 6) arrays [x, y, z, vx, vy, vz] in km and km/s, inertial (GCRF for the Earth);
  - classical elements are [a, e, i, raan, argp, nu] in km and radians; angles are radians unless a
    name ends in _deg;
  - times are SI seconds from an epoch, given as a UTC ISO string ("2024-01-01T00:00:00Z");
  - leading batch dimensions broadcast everywhere.

Float64 policy: importing homa_jax enables JAX's 64-bit mode (`jax_enable_x64`), and the core promotes
every input to float64, so a user never silently gets float32 results. To compute in float32 on purpose,
call the underlying JAX code yourself after `jax.config.update("jax_enable_x64", False)`; homa_jax does
not support that mode.
"""
import jax as _jax

_jax.config.update("jax_enable_x64", True)

from . import anomalies as anomalies  # noqa: E402
from . import constants as constants  # noqa: E402
from . import frames as frames  # noqa: E402
from . import time as time  # noqa: E402
from .anomalies import (  # noqa: E402
    eccentric_to_mean as eccentric_to_mean,
    eccentric_to_true as eccentric_to_true,
    flight_path_angle as flight_path_angle,
    mean_to_eccentric as mean_to_eccentric,
    mean_to_hyperbolic as mean_to_hyperbolic,
    mean_to_true as mean_to_true,
    true_to_eccentric as true_to_eccentric,
    true_to_mean as true_to_mean,
)
from .constants import BODIES as BODIES, EARTH as EARTH, MOON as MOON, SUN as SUN, Body as Body  # noqa: E402
from .constants import JUPITER as JUPITER, MARS as MARS, MERCURY as MERCURY, NEPTUNE as NEPTUNE  # noqa: E402
from .constants import SATURN as SATURN, URANUS as URANUS, VENUS as VENUS  # noqa: E402
from .dynamics import ForceModel as ForceModel, kepler as kepler, propagate as propagate  # noqa: E402
from .dynamics import solver_names as solver_names  # noqa: E402
from .dynamics import Drag as Drag, SolarRadiationPressure as SolarRadiationPressure  # noqa: E402
from .dynamics import propagate_batch as propagate_batch, propagate_with_events as propagate_with_events  # noqa: E402
from .elements import (  # noqa: E402
    coe_to_equinoctial as coe_to_equinoctial,
    coe_to_rv as coe_to_rv,
    equinoctial_to_rv as equinoctial_to_rv,
    period as period,
    rv_to_coe as rv_to_coe,
    rv_to_equinoctial as rv_to_equinoctial,
    validate_coe as validate_coe,
)
from .frames import geodetic as geodetic, gcrf_to_itrf as gcrf_to_itrf  # noqa: E402
from .status import Status as Status  # noqa: E402

__version__ = "0.1.0"

from . import lambert as _lambert_pkg  # noqa: E402
from .lambert import lambert as lambert, lambert_all as lambert_all  # noqa: E402
from .lambert import lambert_with_status as lambert_with_status, solve_lambert as solve_lambert  # noqa: E402
from .lambert import lambert_perturbed as lambert_perturbed  # noqa: E402
from . import optimize as optimize  # noqa: E402
from . import sgp4 as sgp4  # noqa: E402
from . import ccsds as ccsds  # noqa: E402
from . import compiled as compiled  # noqa: E402
