"""Cached CasADi functions of the output-error prediction and its exact Jacobian.

The prediction of every experiment is the foundation's cached
:func:`~thermo_casadi.model.simulate.simulation_function` (exact ZOH +
``mapaccum`` over unrolled blocks) evaluated at the parameter vector, plus the
output baseline. Everything is one MX graph in the full parameter vector
``phi = [theta, ambient_c, x0 of each experiment]``, so ``casadi.jacobian``
gives the exact sensitivities. The data (voltages) is an input, not a
constant, so the functions depend only on the structure, sample time,
squarings, record lengths and initial-state mode, and a second fit of the
same structure re-uses them without building anything.
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca

from ..model.simulate import simulation_function, steady_state_function
from ..model.structure import Structure

INITIAL_STATES = ("zero", "steady", "estimate")


def phi_size(structure: Structure, n_experiments: int, initial_state: str) -> int:
    """Length of ``phi = [theta, ambient_c, x0_1, ..., x0_E]`` (x0 only when estimated)."""
    n_x0 = structure.n * n_experiments if initial_state == "estimate" else 0
    return structure.n_params + 1 + n_x0


def phi_names(structure: Structure, n_experiments: int, initial_state: str) -> tuple[str, ...]:
    """Names of the entries of ``phi``: parameters, ``ambient_c``, ``x0_<experiment>_<state>``."""
    names = (*structure.param_names, "ambient_c")
    if initial_state == "estimate":
        names += tuple(f"x0_{e + 1}_{i + 1}" for e in range(n_experiments) for i in range(structure.n))
    return names


def _prediction(structure: Structure, dt_s: float, squarings: int, lengths: tuple[int, ...], mode: str):
    n_phi = phi_size(structure, len(lengths), mode)
    phi = ca.MX.sym("phi", n_phi)
    V = ca.MX.sym("v", 1, sum(lengths))
    theta = phi[: structure.n_params]
    ambient = phi[structure.n_params]
    parts, off = [], 0
    for e, N in enumerate(lengths):
        Ve = V[:, off : off + N]
        if mode == "estimate":
            start = structure.n_params + 1 + e * structure.n
            x0 = phi[start : start + structure.n]
        elif mode == "steady":
            x0 = steady_state_function(structure)(theta, Ve[0])
        else:
            x0 = ca.DM.zeros(structure.n)
        y = simulation_function(structure, dt_s, squarings, N)(theta, x0, Ve)[0]
        parts.append(y + ambient)
        off += N
    yhat = ca.horzcat(*parts).T
    return phi, V, yhat


@lru_cache(maxsize=32)
def prediction_function(
    structure: Structure, dt_s: float, squarings: int, lengths: tuple[int, ...], initial_state: str
) -> ca.Function:
    """``(phi, v[1 x N]) -> yhat[N]``: the simulated temperature of all experiments, stacked."""
    phi, V, yhat = _prediction(structure, dt_s, squarings, lengths, initial_state)
    return ca.Function("predict", [phi, V], [yhat], ["phi", "v"], ["yhat"])


@lru_cache(maxsize=32)
def prediction_jacobian_function(
    structure: Structure, dt_s: float, squarings: int, lengths: tuple[int, ...], initial_state: str
) -> ca.Function:
    """``(phi, v) -> (yhat[N], d yhat / d phi [N x n_phi])`` with exact (AD) derivatives."""
    phi, V, yhat = _prediction(structure, dt_s, squarings, lengths, initial_state)
    return ca.Function("predict_jac", [phi, V], [yhat, ca.jacobian(yhat, phi)], ["phi", "v"], ["yhat", "jac"])
