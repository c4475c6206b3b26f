"""What a run's minimum times are computed on: the plant, its state during the run, the preview.

A run's ``time_ratio`` (settling / minimum time) compares the controller
with the physical limit of the *same* situation (see
:mod:`thermo_casadi.optimal.actual`): the limit starts from the plant's
actual state when the controller could first act on the change, and gets the
preview the controller gets. "First act" includes the loop's one-sample delay
(:mod:`thermo_casadi.runtime.loop`: the command computed from sample ``k``
reaches the heater at ``k + 1``): a controller that sees ``preview`` samples of
the program beyond the current one first moves the heater ``preview - 1``
samples before the change; one without preview (``0``) one sample *after* it
-- over the change sample the heater still runs the command sent before the
change was known, and the replayed state includes it. The state comes from
replaying the run's logged heater voltages (and fan) through the plant, which
is deterministic:

* on the simulated board, through the **true plant** (the plant file), which
  also gives the noise-free temperature of every sample (``true_c``);
* elsewhere, through the controller's model (the best knowledge there is).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..deprecation import renamed_kwargs
from ..model import HammersteinModel
from ..model.film import Film
from ..optimal.actual import LinearPlant, model_plant, network_plant
from .runlog import input_column

#: The runtime loop's delay: the command computed from reading ``k`` acts from sample ``k + 1``.
LOOP_DELAY_SAMPLES = 1


@dataclass(frozen=True)
class LimitsBasis:
    """Plant, replay and preview for the minimum times of a run.

    Attributes
    ----------
    plants
        ``fan_on -> LinearPlant`` (the same plant for both when the fan does not matter).
    kind
        ``"true_plant"`` or ``"model"``.
    name
        Label recorded in ``metrics.json``.
    preview
        Samples of the program the controller sees beyond the current one when it
        computes a command (0: none; the MPC: ``horizon + 1``).
    hold_tol_c
        During the preview the output stays this close to the old set point.
    replay
        ``log -> (states per sample, noise-free temperature per sample or None)``.
    delay_samples
        Samples from the reading a command is computed from to the heater acting on it
        (the loop's round trip: 1).
    """

    plants: Mapping[bool, LinearPlant]
    kind: str
    name: str
    preview: int
    hold_tol_c: float
    replay: Any
    delay_samples: int = LOOP_DELAY_SAMPLES

    @property
    def lead_samples(self) -> int:
        """How many samples before the set-point change the heater can first act on it (< 0: after)."""
        return self.preview - self.delay_samples

    def states(self, log: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray | None]:
        """``(x_k for every logged sample, true temperature or None)``."""
        return self.replay(log)


def _first_temperature(log: Mapping[str, np.ndarray], ambient_c: float) -> float:
    y = np.asarray(log["temperature_c"], dtype=float)
    first = float(y[np.isfinite(y)][0]) if np.isfinite(y).any() else ambient_c
    return ambient_c if abs(first - ambient_c) < 1.0 else first


@renamed_kwargs({"v_max": "v_max_v"})
def model_basis(
    model: HammersteinModel, v_max_v: float, dt_s: float, preview: int = 0, hold_tol_c: float = 0.01
) -> LimitsBasis:
    """Limits on the controller's model; its state replayed from the logged heater drive.

    Parameters
    ----------
    model
        The controller's model.
    v_max_v, dt_s
        Heater limit (V) and sample time (s).
    preview, hold_tol_c
        The controller's preview in samples, and its hold band during it (C).
    """
    m = model.replace(dt_s=dt_s)
    plant = model_plant(m, v_max_v)

    def replay(log: Mapping[str, np.ndarray]) -> tuple[np.ndarray, None]:
        v = np.nan_to_num(np.asarray(log[input_column(log)], dtype=float))
        if m.structure.input == "power":
            film = m.require_film()
            y = np.nan_to_num(np.asarray(log["temperature_c"], dtype=float), nan=m.ambient_c)
            q = np.asarray(m.q_of_v(film.power_mw(v, y)), dtype=float)
        else:
            q = np.asarray(m.q_of_v(v), dtype=float)
        x = plant.steady_state(_first_temperature(log, m.ambient_c))
        out = np.empty((q.size, x.size))
        for k, qk in enumerate(q):
            out[k] = x
            x = plant.Ad @ x + plant.Bd * qk
        return out, None

    return LimitsBasis({True: plant, False: plant}, "model", model.name, preview, hold_tol_c, replay)


@renamed_kwargs({"v_max": "v_max_v"})
def true_plant_basis(
    sim: Any, v_max_v: float, dt_s: float, preview: int = 0, hold_tol_c: float = 0.01
) -> LimitsBasis:
    """Limits on the simulated board's own plant (:class:`~thermo_casadi.board.simconfig.SimConfig`).

    The replay runs the plant's own integrator on the logged voltages and fan
    states, so its temperature is the noise-free ``true_c`` of every sample.

    Parameters
    ----------
    sim
        The simulated board's configuration (Hammerstein or thermal-network plant).
    v_max_v, dt_s
        Heater limit (V) and sample time (s).
    preview, hold_tol_c
        The controller's preview in samples, and its hold band during it (C).
    """
    if sim.kind == "hammerstein":
        base = model_basis(sim.model, v_max_v, dt_s, preview, hold_tol_c)
        plant = base.plants[True]

        def replay_h(log: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
            x, _ = base.replay(log)
            return x, x @ plant.C + plant.ambient_c

        return LimitsBasis(base.plants, "true_plant", sim.name, preview, hold_tol_c, replay_h)
    p = sim.network
    film = Film(p.R0_ohm, p.A, p.B)
    plants = {}
    for fan in (True, False):
        A, b = p.linear_matrices(fan)
        plants[fan] = network_plant(A, b, p.ambient_c, film, v_max_v, dt_s, sim.name)

    def replay_n(log: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        live = sim.build_plant()
        t0 = _first_temperature(log, p.ambient_c)
        if t0 != p.ambient_c:  # a run that starts warm: from the steady state there
            A, b = p.linear_matrices(True)
            rise = np.linalg.solve(-A, b) * (t0 - p.ambient_c) / np.linalg.solve(-A, b)[0]
            live.t1, live.t2 = p.ambient_c + rise[0], p.ambient_c + rise[1]
        v = np.nan_to_num(np.asarray(log["voltage_v"], dtype=float))
        fan = np.asarray(log.get("fan", np.ones(v.size)), dtype=float) > 0.5
        states = np.empty((v.size, 2))
        for k in range(v.size):
            states[k] = (live.t1 - p.ambient_c, live.t2 - p.ambient_c)
            live.step(float(v[k]), dt_s, bool(fan[k]))
        return states, states[:, 0] + p.ambient_c

    return LimitsBasis(plants, "true_plant", sim.name, preview, hold_tol_c, replay_n)
