"""One set of per-lane outcome codes for propagation (`propagate_with_events`, `propagate_batch`) and
for shooting in a force model (`lambert_perturbed`). Status arrays are int32 arrays of these codes."""
from enum import IntEnum, unique

import jax.numpy as jnp
import numpy as np

from ._array import is_concrete


@unique
class Status(IntEnum):
    """Outcome of one lane; `Status(code).label` reads a code from a status array."""

    OK = 0
    IMPACT = 1         # the radius fell below the threshold: the lane stopped there (an arc of
                       # lambert_perturbed: it passes through the central body)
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


def strict_check(failed, describe):
    """What `strict=True` does with a per-lane failure mask: nothing when no lane failed; otherwise, called
    from Python, a ValueError with `describe(mask)`; under a trace (jit, vmap, grad), a
    `jax.experimental.checkify` check, which a function wrapped in `checkify.checkify` returns as an error
    (and plain `jax.jit` refuses to trace: strict under jit needs checkify)."""
    if is_concrete(failed):
        failed = np.asarray(failed)
        if failed.any():
            raise ValueError(describe(failed))
        return
    from jax.experimental import checkify

    checkify.check(~jnp.any(failed), "{count} of {size} lanes failed (strict=True)", count=jnp.sum(failed),
                   size=jnp.asarray(failed.size))


def lanes_text(mask, at_most: int = 5) -> str:
    """'lanes 3, 8 and 2 more' for the True entries of a mask (flat indices)."""
    idx = np.flatnonzero(mask)
    shown = ", ".join(str(i) for i in idx[:at_most])
    return f"lane{'s' if idx.size > 1 else ''} {shown}" + (f" and {idx.size - at_most} more" if idx.size > at_most else "")
