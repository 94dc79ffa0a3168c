"""Dormand and Prince's 8th-order Runge-Kutta step (the tableau of `diffrax.Dopri8`, 13 evaluations per
step), written out stage by stage for simple vector fields and as a loop over the stages for heavy ones."""
from __future__ import annotations

import diffrax
import jax.numpy as jnp
import numpy as np
from jax import lax

_TABLEAU = diffrax.Dopri8.tableau
_C = np.asarray(_TABLEAU.c[:12])                          # nodes of stages 2..13
_A = [np.asarray(row) for row in _TABLEAU.a_lower[:12]]   # their coefficients
_B = np.asarray(_TABLEAU.b_sol[:13])                      # weights (the 14th stage is first-same-as-last)
STAGES = len(_B)
_A_FULL = np.zeros((STAGES, STAGES))
for _i, _row in enumerate(_A):
    _A_FULL[_i + 1, : len(_row)] = _row
_C_FULL = np.concatenate([[0.0], _C])


def rk8_step_unrolled(f, t, y, h, f0=None):
    """One step with the stages written out: XLA fuses them, the fastest form for a cheap field such as J2.
    f0: f(t, y) where the caller has it (its first stage)."""
    ks = [f(t, y) if f0 is None else f0]
    for c, a in zip(_C, _A):
        ks.append(f(t + c * h, y + h * sum(a_j * k for a_j, k in zip(a, ks) if a_j != 0.0)))
    return y + h * sum(b_j * k for b_j, k in zip(_B, ks) if b_j != 0.0)


def rk8_step(f, t, y, h, f0=None):
    """One step with its 13 stages in a loop: one copy of the field to compile and to differentiate, where
    the unrolled stages of a full force model take about ten times longer. f0: f(t, y) where the caller has it."""
    a, c = jnp.asarray(_A_FULL), jnp.asarray(_C_FULL)

    def stage(i, k):
        return k.at[i].set(f(t + c[i] * h, y + h * jnp.tensordot(a[i], k, axes=1)))

    k = jnp.zeros((STAGES,) + y.shape, y.dtype).at[0].set(f(t, y) if f0 is None else f0)
    k = lax.fori_loop(1, STAGES, stage, k)
    return y + h * jnp.tensordot(jnp.asarray(_B), k, axes=1)
