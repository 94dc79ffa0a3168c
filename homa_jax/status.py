"""One set of per-lane outcome codes for propagation (`propagate_with_events`, `propagate_batch`) and
for shooting in a force model (`lambert_perturbed`). Status arrays are int32 arrays of these codes."""
from enum import IntEnum, unique


@unique
class Status(IntEnum):
    """Outcome of one lane; `Status(code).label` reads a code from a status array."""

    OK = 0
    IMPACT = 1         # the radius fell below the threshold: the lane stopped at the event
    MAX_STEPS = 2      # the adaptive solver used up max_steps
    FAILED = 3         # the adaptive solver failed for another reason
    NON_FINITE = 4     # the state stopped being finite
    NO_GUESS = 5       # no two-body solution to start the shooting from
    NOT_CONVERGED = 6  # the shooting's miss stayed above its tolerance

    @property
    def label(self) -> str:
        return _LABELS[self]


_LABELS = {Status.OK: "ok", Status.IMPACT: "impact", Status.MAX_STEPS: "max_steps", Status.FAILED: "failed",
           Status.NON_FINITE: "non-finite", Status.NO_GUESS: "no two-body solution",
           Status.NOT_CONVERGED: "not converged"}
STATUS_NAMES = {int(s): s.label for s in Status}
