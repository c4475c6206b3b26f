"""The PI-family controller the loop steps: a compiled law plus the state it carries.

The compiled law (generated C through ctypes, or the ``casadi.Function``
fallback; :class:`~thermo_casadi.control.codegen.CompiledLaw`) is a pure
function ``(setpoint, measurement, state, params) -> (v, state,
diagnostics)``; :class:`PiController` keeps the state between samples and
lets another thread change the tuning, applied at the next sample. It
implements :class:`~thermo_casadi.interfaces.Controller`.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..control.codegen import CompiledLaw
from ..control.law import ControlLaw
from ..deprecation import alias_getattr
from ..errors import ConfigError
from ..interfaces import ControlOutput, Preview
from ..model import HammersteinModel


class PiController:
    """A :class:`~thermo_casadi.interfaces.Controller` over a compiled PI-family law.

    Parameters
    ----------
    law
        The compiled (or fallback) law.
    controller
        The symbolic law it was generated from (names of parameters, model, kind).
    label
        Name shown in logs and the GUI (e.g. the preset name).
    params
        Parameter vector the law runs with (default: ``controller.params``).
    """

    def __init__(
        self,
        law: CompiledLaw,
        controller: ControlLaw,
        label: str = "",
        params: Sequence[float] | None = None,
    ) -> None:
        self.law = law
        self.controller = controller
        self.label = label or controller.name
        self._state: list[float] = [0.0] * len(controller.state_names)
        self._params = np.array(controller.params if params is None else params, dtype=float)
        self._pending: np.ndarray | None = None
        self._lock = threading.Lock()
        self._q_domain = controller.options.kind in ("linearizing", "model_following")

    @property
    def kind(self) -> str:
        """The law's kind (``model_following``, ``linearizing``, ``linear_v``)."""
        return self.controller.options.kind

    @property
    def model(self) -> HammersteinModel:
        """The model the law was designed on."""
        return self.controller.model

    def set_preview(self, preview: Preview | None) -> None:
        """A PI does not look ahead: the preview is ignored."""
        del preview

    def run_stats(self) -> dict[str, Any] | None:
        """No run statistics of its own (``None``)."""
        return None

    @property
    def state(self) -> list[float]:
        """The current state (a copy)."""
        return list(self._state)

    @property
    def gains(self) -> tuple[float, float]:
        """Current ``(kc, ti_s)``."""
        names = self.controller.param_names
        p = self._params if self._pending is None else self._pending
        if not p.size:
            return self.controller.gains.kc, self.controller.gains.ti_s
        return float(p[names.index("kc")]), float(p[names.index("ti_s")])

    def retune(self, kc: float, ti_s: float) -> None:
        """New PI gains from the next sample on (thread-safe).

        ``kc`` is in the law's own units: q per C for ``model_following`` and
        ``linearizing``, volts per C for ``linear_v``. The integral is kept in
        the units of the PI output, so only the proportional part changes
        with ``kc``: no jump in steady state.

        Raises
        ------
        ConfigError
            If the gains are not positive, or the law was generated with
            ``parameters: baked`` (regenerate with ``passed`` to tune on line).
        """
        for key, value in (("kc", kc), ("ti_s", ti_s)):
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ConfigError(f"{key} = {value!r}: expected a finite number > 0")
        if not self._params.size:
            raise ConfigError(
                f"controller {self.controller.name!r} has its gains baked into the C code; "
                "generate it with 'parameters: passed' to tune it while running"
            )
        names = self.controller.param_names
        p = self._params.copy()
        p[names.index("kc")] = kc
        p[names.index("ti_s")] = ti_s
        with self._lock:
            self._pending = p

    def reset(self, temperature_c: float, setpoint_c: float) -> None:
        """Bumpless start at the measured temperature."""
        self._apply_pending()
        self._state = [float(x) for x in self.law.initial_state(setpoint_c, temperature_c)]

    def step(self, setpoint_c: float, temperature_c: float) -> ControlOutput:
        """One sample of the law."""
        self._apply_pending()
        v, state, diag = self.law(setpoint_c, temperature_c, self._state)
        self._state = list(state)
        # diagnostics: error_c, demand, applied, u, saturation, integral
        q = diag[2] if self._q_domain else float(self.controller.model.q_of_v(v))
        return ControlOutput(voltage_v=float(v), q=float(q), integral=float(diag[5]), saturated=int(diag[4]))

    def _apply_pending(self) -> None:
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is not None:
            self._params = pending
            self.law.set_params(pending)


__getattr__ = alias_getattr(
    __name__,
    {
        "LoopController": ("thermo_casadi.runtime.controllers.PiController", lambda: PiController),
        "Law": ("thermo_casadi.control.codegen.CompiledLaw", lambda: CompiledLaw),
    },
)
