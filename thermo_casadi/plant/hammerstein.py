"""A Hammerstein model from :mod:`thermo_casadi.model` as the simulated chip."""

from __future__ import annotations

import numpy as np

from ..model import HammersteinModel


class HammersteinPlant:
    """Simulate ``model`` sample by sample with the exact zero-order hold.

    The discretised ``(Ad, Bd)`` are computed once per step length (by the
    model's own CasADi ZOH) and cached, so both the lock-step board (one
    length) and the real-time board (a fixed sub-step) cost one small
    matrix-vector product per step. The fan does not change a Hammerstein
    plant: a model describes the chip under the fan policy it was identified
    with.

    Parameters
    ----------
    model
        The model; its ``ambient_c`` is the heater-off temperature.
    """

    def __init__(self, model: HammersteinModel) -> None:
        self.model = model
        self.ambient_c = float(model.ambient_c)
        self._c = np.array(model.state_space()[2]).ravel()
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.x = np.zeros(model.structure.n)

    @property
    def temperature_c(self) -> float:
        """Model output ``C x + ambient_c``."""
        return float(self._c @ self.x) + self.ambient_c

    def reset(self) -> None:
        """State zero: at ambient, heater off."""
        self.x = np.zeros(self.model.structure.n)

    def step(self, voltage_v: float, dt_s: float, fan_on: bool, steps: int = 1) -> None:
        """``x <- Ad(dt) x + Bd(dt) q(v)``, ``steps`` times."""
        key = round(dt_s, 9)
        mats = self._cache.get(key)
        if mats is None:
            Ad, Bd = self.model.discretise(key)
            mats = self._cache[key] = (Ad, Bd.ravel())
        Ad, Bd = mats
        q = float(self.model.q_of_v(voltage_v))
        x = self.x
        bq = Bd * q
        for _ in range(steps):
            x = Ad @ x + bq
        self.x = x

    def describe(self) -> dict[str, object]:
        """Kind, model name and parameters."""
        return {"kind": "hammerstein", "model": self.model.to_dict()}
