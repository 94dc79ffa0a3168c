import os
import tempfile

os.environ.setdefault("MPLBACKEND", "Agg")
# One XLA compilation cache per test process (each pytest-xdist worker has its own), in a new folder (never
# an earlier run's): tests, and the command-line and example subprocesses they start, reuse the programs
# that one another compiled
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="homa_jax_tests_xla_"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
os.environ.setdefault("HOMA_JAX_CACHE", os.environ["JAX_COMPILATION_CACHE_DIR"])  # the CLI's own setting

import homa_jax  # noqa: E402,F401  (enables float64 before any test builds arrays)

ONE_METRE = 1e-3  # km
ONE_MM = 1e-6  # km
ONE_MM_S = 1e-6  # km/s
ARCSEC = 4.84813681109536e-6  # rad
