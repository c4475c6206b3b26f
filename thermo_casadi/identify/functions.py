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
import numpy as np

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
    # dense, so that the caller can read it straight into a numpy buffer (column-major)
    jac = ca.densify(ca.jacobian(yhat, phi))
    return ca.Function("predict_jac", [phi, V], [yhat, jac], ["phi", "v"], ["yhat", "jac"])


class BufferedCall:
    """Evaluate a CasADi function into preallocated numpy arrays (no DM conversion).

    Converting a dense ``N x p`` DM result to numpy costs about half as much
    as evaluating it; ``Function.buffer`` writes into our arrays instead.
    Outputs are returned as views that the next call overwrites.

    Parameters
    ----------
    function
        A function whose inputs are ``(phi, v)`` and whose outputs are dense.
    v
        The voltage row (fixed for this problem).
    """

    def __init__(self, function: ca.Function, v: np.ndarray) -> None:
        self._buf, self._eval = function.buffer()
        self._phi = np.zeros(function.size1_in(0))
        self._v = np.ascontiguousarray(np.asarray(v, dtype=float).ravel())
        self._out = []
        for i in range(function.n_out()):
            sp = function.sparsity_out(i)
            if not sp.is_dense():
                raise ValueError(f"{function.name()}: output {i} is not dense")
            # CasADi stores column-major: an (r x c) matrix is a C-ordered (c, r) array
            self._out.append(np.zeros((sp.size2(), sp.size1())))
        self._buf.set_arg(0, memoryview(self._phi))
        self._buf.set_arg(1, memoryview(self._v))
        for i, arr in enumerate(self._out):
            self._buf.set_res(i, memoryview(arr))

    def __call__(self, phi: np.ndarray) -> list[np.ndarray]:
        """Outputs at ``phi``, each as a ``(rows, cols)`` view (overwritten by the next call)."""
        self._phi[:] = phi
        self._eval()
        return [arr.T for arr in self._out]
