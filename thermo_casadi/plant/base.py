"""The interface every simulated plant offers to the simulated board."""

from __future__ import annotations

from typing import Protocol


class Plant(Protocol):
    """Chip physics advanced in time under a held heater voltage."""

    ambient_c: float

    @property
    def temperature_c(self) -> float:
        """True temperature of the sensor node now, in C."""
        ...

    def reset(self) -> None:
        """Back to the steady state with the heater off (at ambient)."""
        ...

    def step(self, voltage_v: float, dt_s: float, fan_on: bool, steps: int = 1) -> None:
        """Advance ``steps`` times ``dt_s`` seconds with ``voltage_v`` on the heater (zero-order hold)."""
        ...

    def describe(self) -> dict[str, object]:
        """Machine-readable description for dataset and run metadata."""
        ...
