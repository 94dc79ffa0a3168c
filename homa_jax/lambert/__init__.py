"""Lambert's problem: batched, multi-revolution, differentiable (Izzo 2015)."""
from .api import lambert as lambert, lambert_all as lambert_all, lambert_with_status as lambert_with_status
from .api import solve_lambert as solve_lambert
from .perturbed import lambert_perturbed as lambert_perturbed
