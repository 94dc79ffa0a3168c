import os
import tempfile
from importlib import metadata

os.environ.setdefault("MPLBACKEND", "Agg")
# One XLA compilation cache per test process, in a new folder (never an earlier run's): tests, and the
# command-line and example subprocesses they start, reuse the programs that one another compiled. A
# pytest-xdist worker inherits the folder its controller made and gets its own instead: JAX writes cache
# files in place, so processes sharing a folder could read one another's half-written files.
_PREFIX = "homa_jax_tests_xla_"
_inherited = os.environ.get("JAX_COMPILATION_CACHE_DIR")
if _inherited is None or (os.environ.get("PYTEST_XDIST_WORKER") and os.path.basename(_inherited).startswith(_PREFIX)):
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix=_PREFIX)
    if _inherited is not None and os.environ.get("HOMA_JAX_CACHE") == _inherited:
        os.environ.pop("HOMA_JAX_CACHE")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
# The suite's time is mostly XLA compilation of programs that then run briefly: XLA's older code generator
# for fused loops compiles them in half the time (the same HLO and elementary functions, slower code). It is
# a flag of jaxlib 0.10 (an unknown flag would stop XLA); benchmarks and users keep XLA's default.
if metadata.version("jaxlib").startswith("0.10."):
    os.environ.setdefault("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=false")
os.environ.setdefault("HOMA_JAX_CACHE", os.environ["JAX_COMPILATION_CACHE_DIR"])  # the CLI's own setting

import homa_jax  # noqa: E402,F401  (enables float64 before any test builds arrays)
import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

ONE_METRE = 1e-3  # km
ONE_MM = 1e-6  # km
ONE_MM_S = 1e-6  # km/s
ARCSEC = 4.84813681109536e-6  # rad


# J2 with EGM96's J2 and reference radius, pole along z, mu of EGM96: written here without homa_jax
MU_EGM96, RE_EGM96, J2_EGM96 = 398600.4418, 6378.1363, 1.08262668355e-3


def j2_field(t, y):  # Vallado eq. 8-30, written independently of homa_jax
    r = y[:3]
    rn = np.linalg.norm(r)
    z2, k = (r[2] / rn) ** 2, 1.5 * J2_EGM96 * (RE_EGM96 / rn) ** 2
    factors = np.array([1 + k * (1 - 5 * z2), 1 + k * (1 - 5 * z2), 1 + k * (3 - 5 * z2)])
    return np.concatenate([y[3:], -MU_EGM96 * r / rn**3 * factors])


def scipy_flight(r1, v1, tof, rtol=1e-12):
    """The state (6,) after tof seconds in J2 from [r1, v1], by scipy's DOP853 at rtol = atol = `rtol`."""
    y0 = np.concatenate([r1, v1])
    return solve_ivp(j2_field, (0.0, tof), y0, method="DOP853", rtol=rtol, atol=rtol).y[:, -1] if tof > 0 else y0


# files in order of their time in the suite, longest first: with per-file distribution (pyproject) each
# worker takes the next file when it is done, and the light files fill in at the end, which balances them
_FIRST = ("test_lambert_perturbed.py", "test_rendezvous.py", "test_batch.py", "test_lambert.py",
          "test_rendezvous_table1.py", "test_propagate.py", "test_viewer.py", "test_examples.py",
          "test_cli_plots_examples.py", "test_geopotential.py", "test_kepler.py")


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(_FIRST)))
