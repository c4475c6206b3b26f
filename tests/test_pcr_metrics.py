"""Run metrics against analytic answers on synthetic responses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from thermo_casadi.pcr.metrics import run_metrics, settle_index, transition_metrics


def test_first_order_step_rate_settling_and_no_overshoot() -> None:
    dt, tau, t0, t1 = 0.01, 0.5, 55.0, 95.0
    t = np.arange(0, 10, dt)
    y = t1 + (t0 - t1) * np.exp(-t / tau)
    m = transition_metrics(t, y, t0, t1)
    rate = 0.8 * 40 / (tau * (math.log(10) - math.log(1 / 0.9)))
    assert m["ramp_c_per_s"] == pytest.approx(rate, rel=1e-3)
    t_settle = tau * math.log(40 / 0.5)
    assert t_settle <= m["settle_s"] < t_settle + dt
    assert m["overshoot_c"] == 0.0
    assert m["hold"]["max_abs_error_c"] <= 0.5
    assert m["hold"]["max_error_after_s_c"] == pytest.approx(40 * math.exp(-3 / tau), rel=1e-9)
    assert m["hold"]["time_within_fine_s"] == pytest.approx(10 - tau * math.log(40 / 0.1), abs=2 * dt)


def test_cooling_undershoot_counts_as_overshoot() -> None:
    t = np.arange(0, 5, 0.05)
    dip = 1.5 * np.sin(np.pi * np.clip(t - 2.5, 0, 1))  # a 1.5 C dip centred at 3 s
    y = 55 + 40 * np.exp(-2 * t) - dip
    m = transition_metrics(t, y, 95, 55)
    assert m["overshoot_c"] == pytest.approx(1.5 - 40 * math.exp(-6.0), abs=0.01)
    assert m["ramp_c_per_s"] < 0


def test_settle_index_requires_staying_inside() -> None:
    err = np.array([3, 1, 0.2, 0.7, 0.3, 0.1, 0.0])
    assert settle_index(err, 0.5) == 4
    assert settle_index(np.array([0.1, 0.9]), 0.5) is None
    assert settle_index(np.zeros(3), 0.5) == 0


def test_run_metrics_segments_by_target_and_sums_energy() -> None:
    dt = 0.05
    t = np.arange(0, 20, dt)
    target = np.where(t < 10, 95.0, 55.0)
    temp = np.where(t < 10, 95 - 70 * np.exp(-t / 0.3), 55 + 40 * np.exp(-(t - 10) / 0.6))
    volts = np.where(t < 10, 3.0, 0.0)
    out = run_metrics(
        {"t_s": t, "target_c": target, "temperature_c": temp, "voltage_v": volts},
        heater_resistance_ohm=10.0,
        loop={"overruns": 0},
    )
    first, second = out["transitions"]
    assert (first["from_c"], first["to_c"], second["from_c"], second["to_c"]) == (25, 95, 95, 55)
    assert out["run"]["heater_v2_s"] == pytest.approx(9.0 * 10.0, rel=1e-9)
    assert out["run"]["energy_j"] == pytest.approx(9.0, rel=1e-9)
    assert out["run"]["mean_cooling_c_per_s"] == pytest.approx(second["ramp_c_per_s"])
    assert out["run"]["overruns"] == 0 and out["run"]["unsettled_transitions"] == 0
