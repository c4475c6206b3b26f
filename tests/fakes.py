"""Test doubles for the runtime: a model-backed board and a simple controller.

The real simulated board (thermo_casadi.board) is tested through the real
driver elsewhere; these doubles isolate the loop's own logic. They have the
real types' shape: the board returns the real :class:`Reading` (its flags
are status bits, as from hardware) and the controller implements the real
:class:`~thermo_casadi.interfaces.Controller` Protocol.
"""

from __future__ import annotations

import math

import numpy as np

from thermo_casadi.board.driver import Reading
from thermo_casadi.board.protocol import Status
from thermo_casadi.errors import BoardTimeout
from thermo_casadi.interfaces import ControlOutput, Preview
from thermo_casadi.model import HammersteinModel, paper_model


class ModelBoard:
    """Lock-step board on a Hammerstein model, with the real board's semantics.

    ``exchange(v)`` sets the heater to ``v``, reads the temperature at once
    (before ``v`` acts) and then lets one sample pass with ``v`` applied.
    """

    def __init__(self, model: HammersteinModel | None = None, v_max_v: float = 3.5) -> None:
        self.model = model or paper_model(4)
        self.Ad, self.Bd = self.model.discretise()
        self.x = np.zeros(self.model.structure.n)
        self.v_max_v = v_max_v
        self.voltage = 0.0
        self.applied: list[float] = []
        self.heater_off_calls = 0
        self.fan: bool | None = None
        self.samples = 0
        # fault switches for tests
        self.dead_after: int | None = None
        self.detached_after: int | None = None
        self.stuck_on_after: int | None = None
        self.sensor_open_after: int | None = None
        self.offset_after: tuple[int, float] | None = None

    def temperature(self) -> float:
        return float(self.x[-1]) + self.model.ambient_c

    def exchange(self, voltage_v: float) -> Reading:
        if self.dead_after is not None and self.samples >= self.dead_after:
            raise BoardTimeout("no answer after 3 tries (fake)")
        self.voltage = min(max(voltage_v, 0.0), self.v_max_v)
        status = Status(0)
        temp = self.temperature()
        if self.sensor_open_after is not None and self.samples >= self.sensor_open_after:
            status |= Status.SENSOR_OPEN
            temp = math.nan
        if self.offset_after is not None and self.samples >= self.offset_after[0]:
            temp += self.offset_after[1]
        v = self.voltage
        if self.detached_after is not None and self.samples >= self.detached_after:
            v = 0.0
        if self.stuck_on_after is not None and self.samples >= self.stuck_on_after:
            v = self.v_max_v
        self.applied.append(self.voltage)
        self.x = self.Ad @ self.x + self.Bd.ravel() * float(self.model.q_of_v(v))
        self.samples += 1
        return Reading.of_model(temp, self.voltage, k=self.samples - 1, dt_s=self.model.dt_s, status=status)

    def heater_off(self) -> None:
        self.heater_off_calls += 1
        self.voltage = 0.0

    def set_fan(self, on: bool) -> None:
        self.fan = on


class ProportionalController:
    """q = kc * e with the model's inverse nonlinearity ignored: enough to move the plant."""

    def __init__(self, kc: float = 0.5, v_max_v: float = 3.5) -> None:
        self.kc = kc
        self.v_max_v = v_max_v
        self.resets = 0
        self.previews: list[Preview | None] = []

    @property
    def model(self) -> None:
        return None

    def set_preview(self, preview: Preview | None) -> None:
        self.previews.append(preview)

    def run_stats(self) -> None:
        return None

    def reset(self, temperature_c: float, setpoint_c: float) -> None:
        self.resets += 1

    def step(self, setpoint_c: float, temperature_c: float) -> ControlOutput:
        u = max(0.0, 0.9 * (setpoint_c - 25.0) / 7.96 + self.kc * (setpoint_c - temperature_c))
        v = min(self.v_max_v, math.sqrt(u))
        return ControlOutput(voltage_v=v, q=u, integral=0.0, saturated=int(v >= self.v_max_v))
