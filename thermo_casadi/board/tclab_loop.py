"""A TCLab as the control loop's board: heater 1 in, T1 out, heater 2 held, T2 and heater 2 logged.

:class:`TCLabLoopBoard` gives the loop (``runtime.loop.BoardLike``) what it
asks of any board over :class:`~.tclab_board.TCLabBoard`: ``exchange(u)``
sets heater 1 to ``u`` % (heater 2 to its held value) and returns a
:class:`~.driver.Reading` of T1 whose :attr:`~.driver.Reading.extra` holds
heater 2 and T2 (:attr:`channels` names them); ``exchange_off`` switches
both heaters off and reads, for the run's last row; the TCLab has no fan, so
``set_fan`` does nothing. The board's host limits (70 C, rate, stuck sensor)
raise :class:`~thermo_casadi.errors.SafetyTrip` with the reading that
tripped, so the loop logs it as its ``trip`` row.
"""

from __future__ import annotations

import math
from typing import Any

from ..channels import Channels
from ..errors import ConfigError, SafetyTrip
from .driver import NO_CODE, Reading
from .protocol import Status
from .tclab_board import TCLabBoard, TCLabReading, open_tclab
from .tclab_safety import TCLabLimits


class TCLabLoopBoard:
    """The loop's view of a TCLab (see the module docstring).

    Parameters
    ----------
    lab
        An open TCLab (``open_tclab``); closed by :meth:`close`.
    heater2_pct
        Heater 2, held over the run, % (0..100).
    """

    def __init__(self, lab: TCLabBoard, heater2_pct: float = 0.0) -> None:
        if not 0.0 <= heater2_pct <= 100.0:  # also refuses NaN
            raise ConfigError(f"{lab.device}: heater 2 = {heater2_pct!r} %: expected 0..100")
        self.lab = lab
        self.heater2_pct = float(heater2_pct)
        self.channels: Channels = lab.channels
        self.device = lab.device
        #: No calibration, no simulated DAQ board behind it (the session asks).
        self.calibration = None
        self.simulator = None
        self._k = 0

    @property
    def stats(self) -> Any:
        """The line's counters (``retries``, ``garbage_lines`` ...)."""
        return self.lab.stats

    @property
    def lockstep(self) -> bool:
        """An emulator on the lock-step clock (one plant sample per heater-1 command)."""
        emulator = self.lab.emulator
        return emulator is not None and getattr(emulator.firmware, "clock", "") == "lockstep"

    def _reading(self, r: TCLabReading) -> Reading:
        k, self._k = self._k, self._k + 1
        return Reading(
            t_s=r.t_s,
            board_time_s=k * self.lab.dt_s,  # the samples the board was asked for: the rate check's clock
            seq=k & 0xFFFF,
            adc_code=NO_CODE,
            dac_code=NO_CODE,
            voltage_v=r.q1_pct,  # the loop's "applied input" field, in the input's unit (%)
            temperature_c=r.t1_c,
            status=Status(0),
            extra=(r.q2_pct, r.t2_c),
        )

    def exchange(self, voltage_v: float) -> Reading:
        """Heater 1 to ``voltage_v`` % (the loop's input, in this board's unit), heater 2 held; T1, T2.

        Raises
        ------
        SafetyTrip
            A host limit of the TCLab: heaters off, ``reading`` the sample that tripped.
        BoardError
            The board stopped answering (heaters off attempted).
        """
        u = float(voltage_v)
        try:
            return self._reading(self.lab.sample(u if math.isfinite(u) else 0.0, self.heater2_pct))
        except SafetyTrip as trip:
            if isinstance(trip.reading, TCLabReading):
                trip.reading = self._reading(trip.reading)
            raise

    def exchange_off(self) -> Reading:
        """Both heaters off (confirmed), then T1 and T2: the loop's heater-off row."""
        return self._reading(self.lab.off_sample())

    def heater_off(self) -> int:
        """``Q1 0``, ``Q2 0``, ``X`` (never raises); ``NO_CODE``: the TCLab has no DAC code to confirm."""
        self.lab.heaters_off()
        return NO_CODE

    def set_fan(self, on: bool) -> None:
        """The TCLab has no fan: nothing to switch (its channels say ``fan: False``)."""

    def configure_watchdog(self, timeout_s: float) -> float:
        """The TCLab sketch has no watchdog: the host keeps its deadlines itself; returns 0."""
        return 0.0

    def heartbeat(self) -> None:
        """Nothing to clear on a TCLab (no watchdog flag)."""

    def close(self) -> None:
        """Heaters off (``Q1 0``, ``Q2 0``, ``X``), port closed."""
        self.lab.close()

    def __enter__(self) -> TCLabLoopBoard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_tclab_loop(
    device: str,
    *,
    dt_s: float = 1.0,
    heater2_pct: float = 0.0,
    limits: TCLabLimits | None = None,
    **kwargs: Any,
) -> TCLabLoopBoard:
    """Open a TCLab (:func:`~.tclab_board.open_tclab`) as the loop's board.

    The sample time and heater 2 are checked before the port is opened; a
    lock-step emulator advances its plant's own ``dt_s`` per sample, so a
    different ``dt_s`` is refused there (heaters off, port closed).

    Parameters
    ----------
    device
        ``tclab://``, ``tclab:///dev/ttyACM0`` or ``tclabsim://?...``.
    dt_s
        The sample time, s (at least 0.5).
    heater2_pct
        Heater 2, held over the run, %.
    limits
        The TCLab's host limits (default trip 70 C).
    **kwargs
        Passed to :func:`~.tclab_board.open_tclab` (``timeout_s``, ``retries``, ``boot_wait_s``).

    Returns
    -------
    TCLabLoopBoard

    Raises
    ------
    ConfigError
        A sample time under 0.5 s, heater 2 outside 0..100 %, or a lock-step emulator with another ``dt_s``.
    BoardError
        The port cannot be opened or the board does not answer.
    """
    if not 0.0 <= heater2_pct <= 100.0:
        raise ConfigError(f"{device}: --heater2 {heater2_pct!r}: expected 0..100 %")
    lab = open_tclab(device, dt_s=dt_s, limits=limits, **kwargs)
    try:
        board = TCLabLoopBoard(lab, heater2_pct)
        plant_dt = float(getattr(getattr(lab.emulator, "params", None), "dt_s", dt_s))
        if board.lockstep and abs(plant_dt - dt_s) > 1e-9:
            raise ConfigError(
                f"{device}: sample time {dt_s:g} s: the lock-step emulator advances its plant's dt_s "
                f"({plant_dt:g} s) per sample; use a plant file with dt_s: {dt_s:g} or clock=realtime"
            )
    except BaseException:
        lab.close()
        raise
    return board
