"""Multi-impulse rendezvous optimisation: problem, evolutionary search, gradient refinement, run loop."""
from .de import DEState as DEState, de_init as de_init, de_run as de_run, de_step as de_step
from .de import de_propose as de_propose, de_sample as de_sample, de_select as de_select
from .problem import RendezvousProblem as RendezvousProblem, evaluate_plan as evaluate_plan, fitness as fitness
from .plan import (
    Flight as Flight,
    RendezvousResult as RendezvousResult,
    fly_plan as fly_plan,
    grad_total_dv_wrt_times as grad_total_dv_wrt_times,
    total_dv_of_times as total_dv_of_times,
    verify_plan as verify_plan,
)
from .problem import PlanEvaluation as PlanEvaluation
from .refine import refine as refine
from .run import SEARCH_DEFAULTS as SEARCH_DEFAULTS, SearchSettings as SearchSettings, rendezvous as rendezvous
