import os
import tempfile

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
os.environ.setdefault("HOMA_JAX_CACHE", os.environ["JAX_COMPILATION_CACHE_DIR"])  # the CLI's own setting

import homa_jax  # noqa: E402,F401  (enables float64 before any test builds arrays)

ONE_METRE = 1e-3  # km
ONE_MM = 1e-6  # km
ONE_MM_S = 1e-6  # km/s
ARCSEC = 4.84813681109536e-6  # rad
