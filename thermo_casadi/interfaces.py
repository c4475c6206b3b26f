"""What the control loop steps: the one controller Protocol and its output.

Every controller kind (the PI family in :mod:`thermo_casadi.runtime.controllers`,
the MPC in :mod:`thermo_casadi.mpc.controller`, the GUI's switchable one, the
test doubles) implements :class:`Controller`; the loop, the PCR runner and
the session see nothing else. This module sits at the bottom of the layers
(see ``docs/architecture.md``) so that every controller kind can import it
without importing the loop.

Vocabulary: a *law* is the symbolic ``casadi.Function``
(:class:`~thermo_casadi.control.law.ControlLaw`), a *compiled law* its C or
Function backend (:class:`~thermo_casadi.control.codegen.CompiledLaw`), and a
*controller* is what the loop steps (this Protocol).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:  # type-only: the model layer sits above this module
    from .model import HammersteinModel

#: ``preview(n) -> targets`` of the current and the next ``n - 1`` samples (index 0 = now).
Preview = Callable[[int], Sequence[float]]


@dataclass(frozen=True)
class ControlOutput:
    """One controller step: the voltage to apply and what it knows about itself.

    Attributes
    ----------
    voltage_v
        Heater voltage for the next exchange.
    q
        The heater input the law works in (``u(v)``), NaN if unknown.
    integral
        The integrator state (the MPC: its disturbance estimate).
    saturated
        ``1`` at the upper limit, ``-1`` at the lower one, else ``0``.
    """

    voltage_v: float
    q: float = math.nan
    integral: float = math.nan
    saturated: int = 0


@runtime_checkable
class Controller(Protocol):
    """What the loop steps once per sample (PI family, MPC, GUI switch, test doubles).

    ``set_preview`` and ``run_stats`` are part of the Protocol so that no
    caller has to probe with ``hasattr``: a controller without use for a
    preview ignores it, one without statistics returns ``None``.
    """

    @property
    def model(self) -> HammersteinModel | None:
        """The model the controller was designed on (``None`` if it has none)."""
        ...

    def reset(self, temperature_c: float, setpoint_c: float) -> None:
        """Bumpless start from the measured temperature."""
        ...

    def step(self, setpoint_c: float, temperature_c: float) -> ControlOutput:
        """The command for the coming sample from the set point and the measured temperature."""
        ...

    def set_preview(self, preview: Preview | None) -> None:
        """Give (or remove) the coming targets; controllers without preview ignore it."""
        ...

    def run_stats(self) -> dict[str, Any] | None:
        """Figures for ``metrics.json["controller"]`` after a run (MPC solve times), or ``None``."""
        ...


__all__ = ["ControlOutput", "Controller", "Preview"]
