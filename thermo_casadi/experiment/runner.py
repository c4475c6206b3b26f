"""Run an experiment on a board and log it as a dataset.

The loop is one "set DAC then read ADC" exchange per sample. Row ``k`` of
the dataset holds the voltage ``v_k`` sent at ``t_k`` and the temperature
``y_k`` read in the same exchange (measured as ``v_k`` starts acting), which
is the dataset convention. Under PI, ``v_{k+1}`` is computed from ``y_k``.
Whatever ends the run — its end, Ctrl-C, the software temperature limit, a
board interlock or a lost board — the heater is switched off and the samples
so far are returned, so the caller can always save them.

The input column is named from the board's channels
(:class:`~thermo_casadi.channels.Channels`): ``voltage_v`` and ``command_v``
on the DAQ board (with its ADC/DAC codes, fan, film resistance and power),
``heater1_pct`` and ``command_pct`` on a TCLab, followed by its further
logged channels (``heater2_pct``, ``t2_c``). A board that keeps its own host
limits (a TCLab) stops the run with a :class:`~thermo_casadi.errors.SafetyTrip`;
the sample that tripped is recorded.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..board.driver import Board, Reading
from ..channels import Channels, channels_of
from ..errors import BoardError, ConfigError, SafetyTrip
from .config import ExperimentConfig

Progress = Callable[[int, int, Reading, float, float], None]


@dataclass
class ExperimentResult:
    """Samples and the story of one run.

    Attributes
    ----------
    columns
        Dataset columns by name (``t_s, voltage_v, temperature_c, ...``).
    dt_s
        Sample time of the record.
    stop_reason
        ``"completed"``, ``"interrupted"``, ``"over_temperature"`` (software
        limit), ``"board_over_temperature"``, ``"sensor_fault"``,
        ``"watchdog"``, ``"board_reset"`` or ``"board_error"``.
    error
        The board error that ended the run, if any (re-raised by the caller after saving).
    stop_detail
        What a stop means, when there is more to say (a reading at an ADC rail:
        which rail, and what that means for this front end).
    input_column
        The input's column (``voltage_v``; a TCLab's ``heater1_pct``).
    safety_stop
        The board's own host limits stopped the run (``stop_reason`` is their reason).
    """

    columns: dict[str, np.ndarray]
    dt_s: float
    stop_reason: str
    planned_samples: int
    clock: str
    error: BoardError | None = None
    max_jitter_s: float = 0.0
    flags_seen: dict[str, int] = field(default_factory=dict)
    stop_detail: str = ""
    input_column: str = "voltage_v"
    safety_stop: bool = False

    @property
    def samples(self) -> int:
        """Samples recorded."""
        return int(self.columns["t_s"].size)


class Ticker:
    """Deadlines ``t0 + k * period`` on the monotonic clock: sleep, then spin the last 0.5 ms."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.t0 = time.monotonic()

    def wait(self, k: int) -> float:
        """Wait for tick ``k``; returns the lateness in s (>= 0)."""
        target = self.t0 + k * self.period_s
        while True:
            left = target - time.monotonic()
            if left <= 0:
                return -left
            if left > 0.0015:
                time.sleep(left - 0.001)


def _pi_step(
    kc: float, ti: float, integral: float, e: float, dt: float, u_max: float, dither: float
) -> tuple[float, float]:
    """One PI sample on u = v^2 with conditional integration; returns (v, new integral)."""
    trial = integral + e * dt
    u = kc * (e + trial / ti) + dither
    if (u > u_max and e > 0) or (u < 0 and e < 0):
        trial = integral  # anti-windup: do not integrate further into the limit
        u = kc * (e + trial / ti) + dither
    return math.sqrt(min(max(u, 0.0), u_max)), trial


def run_experiment(
    board: Board | Any, config: ExperimentConfig, progress: Progress | None = None
) -> ExperimentResult:
    """Run ``config`` on ``board``.

    Parameters
    ----------
    board
        An open board (it is not closed here; the heater is switched off at the end): the DAQ
        board, or one with :class:`~thermo_casadi.channels.Channels` (a TCLab's loop board).
    config
        The experiment.
    progress
        Called now and then with ``(k, n, reading, setpoint_c, command_v)``.

    Returns
    -------
    ExperimentResult
    """
    channels = channels_of(board)
    check_input(board, config, channels)
    daq = getattr(board, "calibration", None) is not None  # converter codes, a film to measure
    if daq:
        info = board.info or board.identify()
        lockstep = info.lockstep
        dt = info.sample_period_s if lockstep and info.sample_period_s > 0 else config.dt_s
    else:  # a board that keeps its own sample time (a TCLab's dt_s)
        lockstep, dt = bool(getattr(board, "lockstep", False)), channels.dt_s
    n = config.n_samples(dt)
    v_plan = config.voltage_plan(dt) if config.pi is None else None
    sp_plan = config.setpoint_plan(dt) if config.pi is not None else np.full(n, math.nan)
    dither = config.dither_plan(dt) if config.pi is not None else np.zeros(n)
    v_max_v = channels.input_max
    names = (
        (
            "t_s",
            "voltage_v",
            "temperature_c",
            "setpoint_c",
            "command_v",
            "adc_code",
            "dac_code",
            "fan",
            "status",
            "seq",
            "t_host_s",
            "film_ohm",
            "power_mw",
        )
        if daq
        else (
            "t_s",
            channels.input_column,
            "temperature_c",
            "setpoint_c",
            channels.command_column,
            *channels.logged_columns,
            "t_host_s",
        )
    )
    n_logged = len(channels.logged)
    rows: list[tuple[float, ...]] = []
    flags = {"retries": 0, "watchdog_tripped": 0, "reset_detected": 0}
    fan_on: bool | None = None
    ticker = None if lockstep else Ticker(dt)
    integral = 0.0
    v_cmd = 0.0 if v_plan is None else float(v_plan[0])
    stop_reason = "completed"
    stop_detail = ""
    safety_stop = False
    error: BoardError | None = None
    max_late = 0.0
    every = max(1, n // 10) if lockstep else max(1, round(2.0 / dt))
    last_t = math.nan
    try:
        for k in range(n):
            want_fan = channels.fan and (
                config.fan == "always_on" or (config.fan == "cooling" and _cooling(v_cmd, last_t, sp_plan[k]))
            )
            if want_fan != fan_on:
                board.set_fan(want_fan)
                fan_on = want_fan
            if ticker is not None:
                max_late = max(max_late, ticker.wait(k))
            try:
                r = board.exchange(v_cmd)
            except SafetyTrip as trip:  # the board's own limits: the sample that tripped is data
                if isinstance(trip.reading, Reading):
                    rows.append(_row(board, trip.reading, k * dt, sp_plan[k], v_cmd, daq, n_logged))
                stop_reason, stop_detail, safety_stop = trip.reason, trip.detail, True
                break
            rows.append(_row(board, r, k * dt, sp_plan[k], v_cmd, daq, n_logged))
            last_t = r.temperature_c
            flags["retries"] += r.retries
            flags["watchdog_tripped"] += r.watchdog_tripped
            flags["reset_detected"] += r.reset_detected
            if progress is not None and (k % every == 0 or k == n - 1):
                progress(k, n, r, float(sp_plan[k]), v_cmd)
            reason = _stop_reason(r, config.max_temperature_c)
            if reason:
                stop_reason = reason
                meaning = board.calibration.rail_meaning(r.adc_code) if reason == "sensor_fault" else ""
                if meaning:
                    stop_detail = ("first reading: " if k == 0 else f"sample {k}: ") + meaning
                break
            if k + 1 < n:
                if config.pi is None:
                    v_cmd = float(v_plan[k + 1])  # type: ignore[index]
                else:
                    pi = config.pi
                    e = float(sp_plan[k + 1]) - r.temperature_c
                    v_cmd, integral = _pi_step(
                        pi.kc_v2_per_c, pi.ti_s, integral, e, dt, v_max_v**2, dither[k + 1]
                    )
    except KeyboardInterrupt:
        stop_reason = "interrupted"
    except BoardError as exc:
        stop_reason, error = "board_error", exc
    finally:
        try:
            board.heater_off()
        except BoardError as exc:
            error = error or exc
    cols = np.array(rows, dtype=float).reshape(-1, len(names))
    return ExperimentResult(
        columns={name: cols[:, i] for i, name in enumerate(names)},
        dt_s=dt,
        stop_reason=stop_reason,
        planned_samples=n,
        clock="lockstep" if lockstep else "realtime",
        error=error,
        max_jitter_s=max_late,
        flags_seen=flags,
        stop_detail=stop_detail,
        input_column="voltage_v" if daq else channels.input_column,
        safety_stop=safety_stop,
    )


def check_input(board: Any, config: ExperimentConfig, channels: Channels) -> None:
    """The input must be in the unit the board's input takes; the PI is the DAQ board's (``u = v^2``).

    Raises
    ------
    ConfigError
        One line naming the experiment file, the input's unit and the board's.
    """
    where = config.source or config.name
    device = getattr(board, "device", "the board")
    if config.pi is not None and channels.input.unit != "V":
        raise ConfigError(
            f"{where}: pi: the experiment's PI works on the heater voltage squared; {device}'s input is "
            f"{channels.input.label}: use an open-loop input (step, prbs, multilevel, schedule, replay)"
        )
    if config.pi is None and config.input_unit != channels.input.unit:
        raise ConfigError(
            f"{where}: input in {config.input_unit}, but {device}'s input is {channels.input.label}; "
            + (
                "write the levels in % (v0_pct, low_pct, levels_pct ...)"
                if channels.input.unit == "%"
                else "write the levels in V (v0_v, low_v, levels_v ...)"
            )
        )


def _row(
    board: Any, r: Reading, t_s: float, setpoint_c: float, v_cmd: float, daq: bool, n_logged: int
) -> tuple:
    """One dataset row: the DAQ board's with codes, film and power; another's with its logged channels."""
    if daq:
        return (
            t_s,
            r.voltage_v,
            r.temperature_c,
            setpoint_c,
            v_cmd,
            r.adc_code,
            r.dac_code,
            1.0 if r.fan_on else 0.0,
            int(r.status),
            r.seq,
            r.t_s,
            *_film_power(board.calibration, r.adc_code, r.voltage_v),
        )
    extra = tuple(r.extra) + (math.nan,) * max(0, n_logged - len(r.extra))
    return (t_s, r.voltage_v, r.temperature_c, setpoint_c, v_cmd, *extra[:n_logged], r.t_s)


def _film_power(calibration: Any, adc_code: int, voltage_v: float) -> tuple[float, float]:
    """Film resistance at this sample (ohm) and the heater power it gives with ``voltage_v`` (mW).

    The film is heater and sensor: the same ADC code that gives the temperature
    gives its resistance, so the power ``1000 v^2 / R`` is known at every sample
    (NaN at an ADC rail, where the resistance is not).
    """
    if adc_code <= 0 or adc_code >= calibration.adc_max:
        return math.nan, math.nan
    ohm = calibration.code_to_ohm(adc_code)
    return ohm, 1000.0 * voltage_v * voltage_v / ohm


#: Under PI, "cooling" means the chip is this much above its set point.
COOLING_BAND_C = 1.0


def _cooling(v_cmd: float, temperature_c: float, setpoint_c: float) -> bool:
    """The fan policy ``cooling``: heater off, or (PI) well above the set point."""
    return v_cmd <= 0.0 or temperature_c - setpoint_c > COOLING_BAND_C  # NaN set point: False


def _stop_reason(r: Reading, limit_c: float) -> str:
    if r.over_temperature_latched:
        return "board_over_temperature"
    if r.sensor_fault:
        return "sensor_fault"
    if r.reset_detected:
        return "board_reset"  # the board forgot its watchdog and fan settings: stop, do not guess
    if r.temperature_c > limit_c:
        return "over_temperature"
    return ""


def summary(result: ExperimentResult) -> dict[str, Any]:
    """Machine-readable summary of a run."""
    c = result.columns
    t = c["temperature_c"]
    finite = t[np.isfinite(t)]
    out: dict[str, Any] = {
        "stop_reason": result.stop_reason,
        "samples": result.samples,
        "planned_samples": result.planned_samples,
        "dt_s": result.dt_s,
        "duration_s": result.samples * result.dt_s,
        "clock": result.clock,
        "temperature_c": {
            "min": float(finite.min()) if finite.size else None,
            "max": float(finite.max()) if finite.size else None,
            "final": float(t[-1]) if t.size else None,
        },
        result.input_column: {
            "min": float(c[result.input_column].min()) if t.size else None,
            "max": float(c[result.input_column].max()) if t.size else None,
            "mean": float(c[result.input_column].mean()) if t.size else None,
        },
        "fan_on_share": float(c["fan"].mean()) if t.size and "fan" in c else None,
        "flags": result.flags_seen,
        "error": str(result.error) if result.error else None,
    }
    if result.clock == "realtime":
        out["max_lateness_s"] = result.max_jitter_s
    sp = c["setpoint_c"]
    if t.size and np.isfinite(sp).any():
        e = (sp - t)[np.isfinite(sp - t)]
        out["tracking_rms_c"] = float(np.sqrt(np.mean(e**2))) if e.size else None
    return out
