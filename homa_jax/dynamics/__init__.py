"""Dynamics: analytic two-body motion, force models and numerical propagation."""
from .kepler import kepler as kepler, stumpff as stumpff
from .forces import ForceModel as ForceModel
from .propagate import PropagationResult as PropagationResult, propagate as propagate
from .propagate import propagate_with_events as propagate_with_events
from .solvers import MATLAB_ALIASES as MATLAB_ALIASES, SOLVERS as SOLVERS, solver_names as solver_names
from .nongravitational import Drag as Drag, SolarRadiationPressure as SolarRadiationPressure
from .batch import BatchResult as BatchResult, propagate_batch as propagate_batch
