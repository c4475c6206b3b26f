"""Run an experiment on a board and log it as a dataset.

The loop is one "set DAC then read ADC" exchange per sample. Row ``k`` of
the dataset holds the voltage ``v_k`` sent at ``t_k`` and the temperature
``y_k`` read in the same exchange (measured as ``v_k`` starts acting), which
is the dataset convention. Under PI, ``v_{k+1}`` is computed from ``y_k``.
Whatever ends the run — its end, Ctrl-C, the software temperature limit, a
board interlock or a lost board — the heater is switched off and the samples
so far are returned, so the caller can always save them.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..board.driver import Board, Reading
from ..errors import BoardError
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
    board: Board, config: ExperimentConfig, progress: Progress | None = None
) -> ExperimentResult:
    """Run ``config`` on ``board``.

    Parameters
    ----------
    board
        An open board (it is not closed here; the heater is switched off at the end).
    config
        The experiment.
    progress
        Called now and then with ``(k, n, reading, setpoint_c, command_v)``.

    Returns
    -------
    ExperimentResult
    """
    info = board.info or board.identify()
    lockstep = info.lockstep
    dt = info.sample_period_s if lockstep and info.sample_period_s > 0 else config.dt_s
    n = config.n_samples(dt)
    v_plan = config.voltage_plan(dt) if config.pi is None else None
    sp_plan = config.setpoint_plan(dt) if config.pi is not None else np.full(n, math.nan)
    dither = config.dither_plan(dt) if config.pi is not None else np.zeros(n)
    v_max_v = board.calibration.v_max_v
    names = (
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
    rows: list[tuple[float, ...]] = []
    flags = {"retries": 0, "watchdog_tripped": 0, "reset_detected": 0}
    fan_on: bool | None = None
    ticker = None if lockstep else Ticker(dt)
    integral = 0.0
    v_cmd = 0.0 if v_plan is None else float(v_plan[0])
    stop_reason = "completed"
    stop_detail = ""
    error: BoardError | None = None
    max_late = 0.0
    every = max(1, n // 10) if lockstep else max(1, round(2.0 / dt))
    last_t = math.nan
    try:
        for k in range(n):
            want_fan = config.fan == "always_on" or (
                config.fan == "cooling" and _cooling(v_cmd, last_t, sp_plan[k])
            )
            if want_fan != fan_on:
                board.set_fan(want_fan)
                fan_on = want_fan
            if ticker is not None:
                max_late = max(max_late, ticker.wait(k))
            r = board.exchange(v_cmd)
            rows.append(
                (
                    k * dt,
                    r.voltage_v,
                    r.temperature_c,
                    sp_plan[k],
                    v_cmd,
                    r.adc_code,
                    r.dac_code,
                    1.0 if r.fan_on else 0.0,
                    int(r.status),
                    r.seq,
                    r.t_s,
                    *_film_power(board.calibration, r.adc_code, r.voltage_v),
                )
            )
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
    )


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
        "voltage_v": {
            "min": float(c["voltage_v"].min()) if t.size else None,
            "max": float(c["voltage_v"].max()) if t.size else None,
            "mean": float(c["voltage_v"].mean()) if t.size else None,
        },
        "fan_on_share": float(c["fan"].mean()) if t.size else None,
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
