"""Lambert's problem: batched, multi-revolution, differentiable (Izzo 2015)."""
from .api import lambert as lambert, lambert_all as lambert_all, lambert_with_status as lambert_with_status
from .api import solve_lambert as solve_lambert
from .blocking import Blocking as Blocking  # lambert_izzo(..., blocking=Blocking(...)): speed and memory only
from .izzo import lambert_izzo as lambert_izzo  # the core solver, for callers inside their own jit
from .perturbed import lambert_perturbed as lambert_perturbed
