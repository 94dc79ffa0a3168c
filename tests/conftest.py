import os

os.environ.setdefault("MPLBACKEND", "Agg")

import homa_jax  # noqa: E402,F401  (enables float64 before any test builds arrays)

ONE_METRE = 1e-3  # km
ONE_MM = 1e-6  # km
ONE_MM_S = 1e-6  # km/s
ARCSEC = 4.84813681109536e-6  # rad
