"""ITSE tuning: same optimum from several starts, LM = IPOPT, the paper's gains at the documented horizon."""

from __future__ import annotations

import math

import numpy as np
import pytest

from thermo_casadi.control.margins import loop_margins
from thermo_casadi.control.tuning import TuneOptions, desired_response, itse, sweep, tune_itse
from thermo_casadi.errors import ConfigError
from thermo_casadi.lm import levenberg_marquardt
from thermo_casadi.model import default_model, paper_model

PAPER_KC, PAPER_TI = 0.2107, 0.2242  # paper section 4.4: model 4, tau 0.2 s, dt 0.055 s


def test_desired_response_is_the_analytic_second_order_step() -> None:
    tau, dt = 0.2, 0.055
    y = desired_response(tau, dt, 40)
    zeta, wn = 1.414 / 2, 1 / tau
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.arange(41) * dt
    exact = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    np.testing.assert_allclose(y, exact, atol=1e-14)


@pytest.mark.parametrize("solver", ["lm", "ipopt"])
def test_several_starts_reach_the_same_optimum(solver: str) -> None:
    model = default_model()
    results = [
        tune_itse(model, TuneOptions(solver=solver, start=start))
        for start in [(0.05, 0.1), (0.1, 0.5), (1.0, 0.05), (0.01, 3.0)]
    ]
    for r in results:
        assert r.converged
        assert r.kc == pytest.approx(results[0].kc, rel=1e-7)
        assert r.ti_s == pytest.approx(results[0].ti_s, rel=1e-7)


def test_lm_and_ipopt_agree_and_the_optimum_is_a_minimum() -> None:
    model = default_model()
    lm = tune_itse(model, TuneOptions(solver="lm"))
    ip = tune_itse(model, TuneOptions(solver="ipopt"))
    assert lm.kc == pytest.approx(ip.kc, rel=1e-7) and lm.ti_s == pytest.approx(ip.ti_s, rel=1e-7)
    assert lm.itse == pytest.approx(ip.itse, rel=1e-10)
    for dk, dti in [(1.01, 1), (0.99, 1), (1, 1.01), (1, 0.99)]:
        assert itse(model, lm.options, lm.kc * dk, lm.ti_s * dti) > lm.itse


def test_reproduces_the_paper_within_5_percent_at_the_documented_horizon() -> None:
    result = tune_itse(default_model(), TuneOptions(tau_s=0.2, dt_s=0.055, horizon_s=1.25))
    assert result.options.n_samples == 22
    assert result.kc == pytest.approx(PAPER_KC, rel=0.05)  # 0.2049: -2.8 %
    assert result.ti_s == pytest.approx(PAPER_TI, rel=0.05)  # 0.2276: +1.5 %
    assert result.kc == pytest.approx(0.20489, rel=1e-4) and result.ti_s == pytest.approx(0.22756, rel=1e-4)
    # the whole range 1.21 <= horizon < 1.265 is the same 22-sample problem
    same = tune_itse(default_model(), TuneOptions(horizon_s=1.21))
    assert same.kc == pytest.approx(result.kc, rel=1e-9)


def test_longer_horizons_move_away_from_the_paper() -> None:
    long = tune_itse(default_model(), TuneOptions(horizon_s=3.0))
    assert long.kc > 1.15 * PAPER_KC and long.ti_s > 1.15 * PAPER_TI  # ~0.257, ~0.278


def test_integral_after_output_is_the_same_loop_with_kc_shifted_by_ki_dt() -> None:
    model = default_model()
    before = tune_itse(model, TuneOptions(discretisation="before"))
    after = tune_itse(model, TuneOptions(discretisation="after"))
    ki = before.kc / before.ti_s
    assert after.kc == pytest.approx(before.kc + ki * 0.055, rel=1e-6)
    assert after.kc / after.ti_s == pytest.approx(ki, rel=1e-6)
    assert after.itse == pytest.approx(before.itse, rel=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"tau_s": 0}, r"tau_s = 0: expected a finite number > 0"),
        ({"horizon_s": 0.06}, r"horizon_s = 0.06: expected at least two samples"),
        ({"solver": "newton"}, r"solver = 'newton': expected one of lm, ipopt"),
        ({"discretisation": "tustin"}, r"discretisation = 'tustin'"),
        ({"start": (0.1, -1)}, r"start = \(0.1, -1\)"),
    ],
)
def test_bad_tune_options(kwargs: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        TuneOptions(**kwargs)


def test_lm_solves_a_known_least_squares_problem() -> None:
    """Rosenbrock as residuals: r = (10 (x2 - x1^2), 1 - x1), minimum at (1, 1)."""

    def fun(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]])
        J = np.array([[-20 * x[0], 10.0], [-1.0, 0.0]])
        return r, J

    x, report = levenberg_marquardt(lambda x: fun(x)[0], fun, np.array([-1.2, 1.0]))
    assert report.converged
    np.testing.assert_allclose(x, [1.0, 1.0], atol=1e-8)


def _closed_loop_spectral_radius(model, kc: float, ti: float, gain: float, dt: float) -> float:
    """Poles of the sampled loop with the PI ('before') and an extra loop gain."""
    Ad, Bd = model.discretise(dt)
    n = Ad.shape[0]
    c = np.zeros(n)
    c[-1] = 1
    ki_dt = kc / ti * dt
    # state (x, z): e = -y (regulator); z+ = z + ki dt e; q = gain (kc e + z+)
    bd = Bd.ravel()
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = Ad - gain * np.outer(bd, c) * (kc + ki_dt)
    M[:n, n] = gain * bd
    M[n, :n] = -ki_dt * c
    M[n, n] = 1
    return float(np.max(np.abs(np.linalg.eigvals(M))))


@pytest.mark.parametrize("kc_ti", [(0.2107, 0.2242), (0.77, 0.2135)])
def test_gain_margin_is_where_the_sampled_loop_becomes_unstable(kc_ti: tuple) -> None:
    model = default_model()
    kc, ti = kc_ti
    m = loop_margins(model, kc, ti, 0.055, "before")
    assert 1 < m.sensitivity_peak < 2 and 50 < m.phase_margin_deg < 90
    assert _closed_loop_spectral_radius(model, kc, ti, 0.98 * m.gain_margin, 0.055) < 1
    assert _closed_loop_spectral_radius(model, kc, ti, 1.02 * m.gain_margin, 0.055) > 1


def test_tau_sweep_trades_speed_for_robustness() -> None:
    points = sweep(paper_model(4), TuneOptions(), taus_s=[0.05, 0.1, 0.2, 0.5])
    rise = [p.rise_time_s for p in points]
    gm = [p.margins.gain_margin for p in points]
    assert rise == sorted(rise) and gm == sorted(gm)  # slower desired response -> more margin
    assert points[0].margins.sensitivity_peak > points[2].margins.sensitivity_peak
    assert points[2].result.kc == pytest.approx(0.20489, rel=1e-4)  # tau 0.2 at horizon 1.25 s


@pytest.mark.parametrize("discretisation", ["before", "after"])
def test_what_is_tuned_is_what_runs(discretisation: str) -> None:
    """The linearizing law on the Hammerstein plant, for a 1 C step, is the tuner's linear loop."""
    from thermo_casadi.control import linearizing_pi, setpoint_steps, simulate_closed_loop
    from thermo_casadi.control.tuning import linear_loop_response

    model = paper_model(5)  # m = 3: the Newton inversion is in the loop too
    opts = TuneOptions(discretisation=discretisation)
    tuned = tune_itse(model, opts)
    ctl = linearizing_pi(model, tuned.gains, 3.5, discretisation=discretisation)
    r = setpoint_steps([60.0, 61.0], [0.055, 3.0], model.dt_s)
    res = simulate_closed_loop(model, ctl, r)
    Ad, Bd = model.discretise()
    n = r.size - 1
    y_lin = [
        float(v) for v in linear_loop_response(Ad, Bd, tuned.kc, tuned.ti_s, 0.055, discretisation, n - 1)
    ]
    np.testing.assert_allclose(res.temperature_c[1:] - 60.0, y_lin, atol=1e-10)
