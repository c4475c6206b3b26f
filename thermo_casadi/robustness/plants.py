"""Many simulated chips stepped together: the plant physics of :mod:`thermo_casadi.plant` on arrays.

A batch holds one plant kind (Hammerstein or thermal network) of one
structure; each chip has its own parameters. The arithmetic is the
single-chip plants' (the Hammerstein exact ZOH from the model's own
discretisation, the network's :func:`~thermo_casadi.plant.network.network_rk4`),
so chip ``i`` of a batch follows the same trajectory as
:class:`~thermo_casadi.plant.HammersteinPlant` or
:class:`~thermo_casadi.plant.ThermalNetworkPlant` built from its parameters.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields
from functools import lru_cache
from typing import Protocol

import casadi as ca
import numpy as np

from ..errors import ConfigError
from ..model import HammersteinModel
from ..model.discretize import squarings_for
from ..model.simulate import discretisation_function
from ..model.structure import Structure
from ..plant import NetworkParams
from ..plant.network import network_rk4


class BatchPlant(Protocol):
    """Chips advanced together under held heater voltages."""

    @property
    def temperature_c(self) -> np.ndarray:
        """True temperature of each chip's sensor node, shape ``(N,)``."""
        ...

    def step(self, voltage_v: np.ndarray, dt_s: float, fan_on: np.ndarray) -> None:
        """Advance every chip by ``dt_s`` with its own voltage and fan state."""
        ...


class HammersteinBatch:
    """``x <- Ad x + Bd q(v)`` for chips with their own model parameters (one structure).

    Parameters
    ----------
    models
        One model per chip; all of one structure.
    dt_s
        The step length (the board's sample time).
    """

    def __init__(self, models: Sequence[HammersteinModel], dt_s: float) -> None:
        structures = {m.structure for m in models}
        if len(structures) != 1:
            raise ConfigError(
                f"a batch of Hammerstein chips needs one structure, got {len(structures)}: "
                + ", ".join(sorted(s.label for s in structures))
            )
        self.structure = models[0].structure
        self.theta = np.stack([m.theta for m in models], axis=1)  # (P, N): columns per chip
        self.Ad, self.Bd = _discretise_all(models, round(dt_s, 9), self.theta)
        self.ambient_c = np.array([m.ambient_c for m in models], dtype=float)
        self.x = np.zeros((len(models), self.structure.n))

    @property
    def temperature_c(self) -> np.ndarray:
        """Output ``C x + ambient`` (``C`` picks the last state)."""
        return self.x[:, -1] + self.ambient_c

    def step(self, voltage_v: np.ndarray, dt_s: float, fan_on: np.ndarray) -> None:
        """One zero-order-hold step (the fan does not change a Hammerstein chip)."""
        s = self.structure
        q = np.asarray(s.q_of_u(s.u_of_v(voltage_v), self.theta), dtype=float)
        bq = self.Bd * q[:, None]
        x = self.x
        n = s.n
        # the row-by-column sum in the order numpy's matmul uses for the single chip
        new = np.empty_like(x)
        for i in range(n):
            acc = self.Ad[:, i, 0] * x[:, 0]
            for j in range(1, n):
                acc = acc + self.Ad[:, i, j] * x[:, j]
            new[:, i] = acc
        self.x = new + bq


def _discretise_all(
    models: Sequence[HammersteinModel], dt_s: float, theta: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Every chip's exact ZOH ``(Ad (N, n, n), Bd (N, n))``: the model's own CasADi function, mapped.

    Chips are grouped by the number of squarings each needs (as
    :meth:`HammersteinModel.discretise` chooses it), so each gets the same
    numbers as its own ``discretise`` call, at one call per group.
    """
    structure = models[0].structure
    n = structure.n
    Ad, Bd = np.zeros((len(models), n, n)), np.zeros((len(models), n))
    squarings = _squarings_all(structure, theta, dt_s)
    for s in np.unique(squarings):
        idx = np.flatnonzero(squarings == s)
        a, b = discretisation_function(structure, dt_s, int(s)).map(idx.size)(theta[:, idx])
        Ad[idx] = np.array(a).reshape(n, idx.size, n).transpose(1, 0, 2)  # columns are chips' blocks
        Bd[idx] = np.array(b).T
    return Ad, Bd


def _squarings_all(structure: Structure, theta: np.ndarray, dt_s: float) -> np.ndarray:
    """Per chip, the squarings :meth:`HammersteinModel.discretise` picks (one mapped call, not N).

    ``(A, B)`` come from the structure's own ``state_space`` evaluated for all
    chips at once; the norm is :func:`~thermo_casadi.model.discretize.augmented_norm`'s
    (columns of ``|[[A, B], [0, 0]] dt|`` summed in the same order), per chip.
    """
    n, count = structure.n, theta.shape[1]
    a, b = _state_space_function(structure).map(count)(theta)
    M = np.zeros((count, n + 1, n + 1))
    M[:, :n, :n] = np.array(a).reshape(n, count, n).transpose(1, 0, 2)
    M[:, :n, n] = np.array(b).T
    norms = np.abs(M * dt_s).sum(axis=1).max(axis=1)
    return np.array([squarings_for(float(x)) for x in norms], dtype=int)


@lru_cache(maxsize=32)
def _state_space_function(structure: Structure) -> ca.Function:
    """``theta -> (A, B)`` of ``structure``, built once per structure (a study makes a batch per chunk)."""
    sym = ca.SX.sym("theta", structure.n_params)
    A, B, _ = structure.state_space(sym)
    return ca.Function("state_space", [sym], [A, B])


class NetworkBatch:
    """The two-node thermal network for chips with their own :class:`NetworkParams`.

    Parameters
    ----------
    params
        One parameter set per chip.
    """

    def __init__(self, params: Sequence[NetworkParams]) -> None:
        self.params = NetworkParams(
            **{
                f.name: np.array([getattr(p, f.name) for p in params], dtype=float)
                for f in fields(NetworkParams)
            }
        )
        self.t1 = self.params.ambient_c.copy()
        self.t2 = self.params.ambient_c.copy()

    @property
    def temperature_c(self) -> np.ndarray:
        """Temperature of node 1 (the film) per chip."""
        return self.t1

    def step(self, voltage_v: np.ndarray, dt_s: float, fan_on: np.ndarray) -> None:
        """RK4 over ``dt_s`` with the single chip's sub-steps."""
        self.t1, self.t2 = network_rk4(self.params, self.t1, self.t2, voltage_v, dt_s, fan_on, 1)
