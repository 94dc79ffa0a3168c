"""The catalogue of ODE solvers, by diffrax name and by the MATLAB names the HOMA toolbox uses.

MATLAB name -> nearest diffrax solver, and why:
  ode45  -> Dopri5    same method: Dormand-Prince 5(4) with adaptive steps.
  ode23  -> Bosh3     same method: Bogacki-Shampine 3(2).
  ode113 -> Dopri8    ode113 is variable-order Adams-Bashforth-Moulton for tight tolerances; diffrax has
                      no multistep method, and its high-order explicit Dormand-Prince 8(7) serves the
                      same purpose (smooth orbital problems at 1e-10..1e-13).
  ode15s -> Kvaerno5  ode15s is variable-order NDF for stiff problems; Kvaerno5 is diffrax's highest-order
                      L-stable implicit (ESDIRK) method.
  ode23s -> Kvaerno3  ode23s is a 2nd-order Rosenbrock method for stiff problems at loose tolerances;
                      Kvaerno3 is the low-order L-stable ESDIRK.
  ode23t -> Kvaerno3  ode23t is the trapezoidal rule with a free interpolant; Kvaerno3's first implicit
                      stage is the trapezoidal rule, and it adds the error estimate.
"""
from __future__ import annotations

import diffrax

SOLVERS = {
    "tsit5": diffrax.Tsit5,
    "dopri5": diffrax.Dopri5,
    "dopri8": diffrax.Dopri8,
    "bosh3": diffrax.Bosh3,
    "heun": diffrax.Heun,
    "kvaerno3": diffrax.Kvaerno3,
    "kvaerno4": diffrax.Kvaerno4,
    "kvaerno5": diffrax.Kvaerno5,
}

MATLAB_ALIASES = {
    "ode45": "dopri5",
    "ode23": "bosh3",
    "ode113": "dopri8",
    "ode15s": "kvaerno5",
    "ode23s": "kvaerno3",
    "ode23t": "kvaerno3",
}


def solver_names() -> list[str]:
    """The names `hj.propagate(solver=...)` takes: the catalogue's own, then the MATLAB-style aliases."""
    return sorted(SOLVERS) + sorted(MATLAB_ALIASES)


def get_solver(name: str):
    """A diffrax solver instance from a catalogue name (case-insensitive); ValueError lists valid names."""
    if not isinstance(name, str):
        raise TypeError(f"solver must be a name, got {type(name).__name__}; valid names: {', '.join(solver_names())}")
    key = name.strip().lower()
    key = MATLAB_ALIASES.get(key, key)
    if key not in SOLVERS:
        raise ValueError(f"unknown solver {name!r}; valid names: {', '.join(solver_names())}")
    return SOLVERS[key]()
