"""The controller law: polynomial inversion, saturation mapping, anti-windup, bumpless start, baselines."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from thermo_casadi.control import (
    ControllerOptions,
    Gains,
    build_controller,
    linear_pi_on_v,
    linearizing_pi,
    setpoint_steps,
    simulate_closed_loop,
    step_metrics,
)
from thermo_casadi.control.inversion import increasing_range, invert_q, poly_q
from thermo_casadi.errors import ConfigError
from thermo_casadi.model import HammersteinModel, Structure, default_model, paper_model

PAPER_GAINS = Gains(0.2107, 0.2242)


def _inverse_function(p: list[float], u_max: float) -> ca.Function:
    q = ca.SX.sym("q")
    return ca.Function("inv", [q], [invert_q(q, p, u_max)])


@pytest.mark.parametrize(
    ("p", "v_max_v"),
    [
        ([], 3.5),  # m = 1 (paper model 3)
        ([0.0129], 3.5),  # m = 2 (paper model 4)
        ([0.0142, 0.0010], 3.5),  # m = 3 (paper model 5)
        ([-0.02, 0.004, -0.0001], 3.5),  # m = 4, curved both ways but increasing on the range
        ([-0.04], 3.5),  # m = 2 with a falling derivative (u_top = 12.5 > 12.25)
    ],
)
def test_polynomial_inversion_is_exact_over_the_operating_range(p: list[float], v_max_v: float) -> None:
    u_max = v_max_v**2
    u = np.concatenate([np.linspace(0.0, u_max, 2001), [1e-12, u_max * (1 - 1e-15)]])
    q = np.array([poly_q(x, p) for x in u])
    u_back = np.array(_inverse_function(p, u_max).map(u.size)(q.reshape(1, -1))).ravel()
    np.testing.assert_allclose(u_back, u, rtol=2e-14, atol=1e-14)


def test_increasing_range_finds_the_stationary_point() -> None:
    assert increasing_range([]) == np.inf
    assert increasing_range([0.0129]) == np.inf
    assert increasing_range([-0.04]) == pytest.approx(12.5)  # dq/du = 1 - 0.08 u


def test_v_max_beyond_the_invertible_range_is_refused() -> None:
    model = HammersteinModel(
        Structure(n=2, m=2), {"a1": 2.657, "a2": 0.281, "b1": 9.781, "b2": 2.236, "p1": -0.05}
    )
    with pytest.raises(ConfigError, match=r"v_max_v = 3\.5: u = 12\.25 lies beyond u = 10.*lower v_max_v"):
        linearizing_pi(model, PAPER_GAINS, 3.5)
    linearizing_pi(model, PAPER_GAINS, 3.1)  # u = 9.61 < 10 is fine


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"anti_windup": "clamp"},
            "anti_windup = 'clamp': expected one of conditional, back_calculation, none",
        ),
        ({"discretisation": "middle"}, "discretisation = 'middle': expected one of before, after"),
        ({"name": "bad name"}, "expected a C identifier"),
        ({"tracking_time_s": -1.0}, "tracking_time_s = -1.0"),
    ],
)
def test_bad_options_name_key_and_value(kwargs: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        ControllerOptions(**kwargs)


def test_bad_gains_and_v_max() -> None:
    with pytest.raises(ConfigError, match=r"gains.kc = -1: expected a finite number > 0"):
        Gains(-1, 0.2)
    with pytest.raises(ConfigError, match=r"v_max_v = 0: expected a finite number of volts > 0"):
        linearizing_pi(default_model(), PAPER_GAINS, 0)


def test_the_law_inverts_the_model_and_saturates_in_volts() -> None:
    model = default_model()
    c = linearizing_pi(model, PAPER_GAINS, 3.5)
    kc, dt, ki = PAPER_GAINS.kc, model.dt_s, PAPER_GAINS.ki
    # unsaturated: the plant's q(v) equals the PI demand kc e + z + ki dt e (integral updated before use)
    v, z, d = c(60.0, 58.0, [4.0])
    demand = kc * 2 + 4.0 + ki * dt * 2
    assert z[0] == pytest.approx(4.0 + ki * dt * 2, rel=1e-15)
    assert float(model.q_of_v(v)) == pytest.approx(demand, rel=1e-14)
    assert d[1] == pytest.approx(demand) and d[2] == pytest.approx(demand) and d[4] == 0
    # saturated high: v = v_max_v, applied q = q(v_max_v), flag +1, integral frozen (conditional)
    v, z, d = c(95.0, 30.0, [4.0])
    assert v == 3.5 and d[2] == pytest.approx(float(model.q_of_v(3.5)), rel=1e-15) and d[4] == 1
    assert z[0] == 4.0
    # saturated low: v = 0, flag -1, integral frozen
    v, z, d = c(55.0, 95.0, [4.0])
    assert v == 0.0 and d[2] == 0.0 and d[4] == -1 and z[0] == 4.0
    # zero error in steady state: the output holds the integral
    v, z, d = c(70.0, 70.0, [5.0])
    assert float(model.q_of_v(v)) == pytest.approx(5.0, rel=1e-14) and z[0] == 5.0


def test_back_calculation_pulls_the_integral_towards_the_limit() -> None:
    model = default_model()
    c = linearizing_pi(model, PAPER_GAINS, 3.5, anti_windup="back_calculation", tracking_time_s=0.5)
    _, z, _ = c(95.0, 30.0, [4.0])
    e = 65.0
    z_cand = 4.0 + PAPER_GAINS.ki * model.dt_s * e
    demand = PAPER_GAINS.kc * e + z_cand
    expected = z_cand + model.dt_s / 0.5 * (float(model.q_of_v(3.5)) - demand)
    assert z[0] == pytest.approx(expected, rel=1e-14) and z[0] < z_cand - 0.5


def test_integral_after_output_discretisation() -> None:
    model = default_model()
    c = linearizing_pi(model, PAPER_GAINS, 3.5, discretisation="after", anti_windup="none")
    v, z, _ = c(60.0, 58.0, [4.0])
    assert float(model.q_of_v(v)) == pytest.approx(PAPER_GAINS.kc * 2 + 4.0, rel=1e-14)
    assert z[0] == pytest.approx(4.0 + PAPER_GAINS.ki * model.dt_s * 2, rel=1e-15)


@pytest.mark.parametrize("discretisation", ["before", "after"])
@pytest.mark.parametrize("kind", ["linearizing", "linear_v"])
def test_bumpless_start_holds_the_current_temperature(kind: str, discretisation: str) -> None:
    model = paper_model(5)
    c = build_controller(model, PAPER_GAINS, 3.5, ControllerOptions(kind=kind, discretisation=discretisation))
    res = simulate_closed_loop(model, c, np.full(200, 72.0), initial_temperature_c=72.0)
    np.testing.assert_allclose(res.temperature_c, 72.0, atol=1e-9)
    # and from a temperature off the set point, the first output is the steady-state input of 60 C
    z0 = c.initial_state(72.0, 60.0)
    v, _, d = c(72.0, 60.0, z0)
    q_hold = (60.0 - model.ambient_c) / model.dc_gain()
    if kind == "linearizing":
        assert d[1] == pytest.approx(q_hold, rel=1e-12)
    else:
        assert float(model.q_of_v(v)) == pytest.approx(q_hold, rel=1e-12)


def test_baked_and_passed_parameters_give_the_same_law() -> None:
    model = paper_model(5)
    passed = linearizing_pi(model, PAPER_GAINS, 3.3)
    baked = linearizing_pi(model, PAPER_GAINS, 3.3, parameters="baked")
    assert baked.params.size == 0 and passed.params.size == 8
    assert passed.param_names == ("kc", "ti_s", "v_max_v", "tt_s", "ambient_c", "dc_gain", "p1", "p2")
    for r, y, z in [(60, 58, 3.0), (95, 30, 0.0), (25, 90, 8.0), (72, 72, 5.5)]:
        a, b = passed(r, y, [z]), baked(r, y, [z])
        assert a[0] == pytest.approx(b[0], rel=1e-14, abs=1e-15)
        np.testing.assert_allclose(a[2], b[2], rtol=1e-14, atol=1e-15)


def test_passed_parameters_change_the_law_without_rebuilding() -> None:
    model = default_model()
    c = linearizing_pi(model, PAPER_GAINS, 3.5)
    p = np.array(c.params)
    p[2] = 3.0  # v_max_v
    v, _, d = c(95.0, 30.0, [0.0], params=p)
    assert v == 3.0 and d[4] == 1


# -- closed loop on the paper's model (Figs. 10-12) ----------------------------------------------


def test_anti_windup_cuts_the_overshoot_of_a_saturating_step() -> None:
    """Figs. 10 vs 11: 25 -> 95 C with v_max_v 3.0 V saturates for seconds."""
    model = default_model()
    r = setpoint_steps([25.0, 95.0], [1.0, 20.0], model.dt_s)
    k = round(1.0 / model.dt_s)
    out = {}
    for aw in ("conditional", "back_calculation", "none"):
        res = simulate_closed_loop(model, linearizing_pi(model, PAPER_GAINS, 3.0, anti_windup=aw), r)
        assert np.count_nonzero(res.saturation == 1) * model.dt_s > 2.0  # really saturated for > 2 s
        out[aw] = step_metrics(res, k, r.size, band_c=0.5)
    assert out["none"].overshoot_c > 1.5  # winds up: 1.63 C
    assert out["conditional"].overshoot_c < 0.3  # 0.27 C
    assert out["back_calculation"].overshoot_c < 0.35
    assert out["none"].overshoot_c > 5 * out["conditional"].overshoot_c


def test_anti_windup_on_cooling_saturates_at_zero_volts() -> None:
    model = default_model()
    r = setpoint_steps([95.0, 55.0], [1.0, 20.0], model.dt_s)
    k = round(1.0 / model.dt_s)
    und = {}
    for aw in ("conditional", "none"):
        res = simulate_closed_loop(model, linearizing_pi(model, PAPER_GAINS, 3.5, anti_windup=aw), r)
        assert np.count_nonzero(res.saturation == -1) > 10
        und[aw] = step_metrics(res, k, r.size).overshoot_c
    assert und["none"] > 2 * und["conditional"]


def _normalised_step(model, controller, level: float, step: float) -> tuple[np.ndarray, object]:
    r = setpoint_steps([level, level + step], [1.0, 6.0], model.dt_s)
    k = round(1.0 / model.dt_s)
    res = simulate_closed_loop(model, controller, r)
    assert not res.saturation.any()
    return (res.temperature_c[k:] - level) / step, step_metrics(res, k, r.size, band_c=0.1 * abs(step))


def test_linearizing_pi_performs_equally_at_55_72_95_but_linear_pi_degrades() -> None:
    """Fig. 12: the linear PI on v tuned at 55 C is off-design at 72 and 95 C; the linearizing PI is not."""
    model = default_model()
    nonlinear = linearizing_pi(model, PAPER_GAINS, 3.5)
    linear = linear_pi_on_v(model, PAPER_GAINS, 3.5, operating_point_c=55.0)
    design, design_m = _normalised_step(model, nonlinear, 55.0, 2.0)
    for level in (55.0, 72.0, 95.0):
        for step in (2.0, -2.0):
            y, m = _normalised_step(model, nonlinear, level, step)
            np.testing.assert_allclose(y, design, atol=1e-9)  # the same linear loop everywhere
            assert m.rise_time_s == pytest.approx(design_m.rise_time_s)
    deviation = {}
    rise = {}
    for level in (55.0, 72.0, 95.0):
        y, m = _normalised_step(model, linear, level, 2.0)
        deviation[level] = float(np.sqrt(np.mean((y - design) ** 2)))
        rise[level] = m.rise_time_s
    # at 55 C the linear PI is (to first order) the designed loop ...
    assert deviation[55.0] < 0.02 and rise[55.0] == pytest.approx(design_m.rise_time_s, abs=0.06)
    # ... at 72 and 95 C the local gain is 1.3x and 1.6x higher and the response is off-design
    assert deviation[72.0] > 3 * deviation[55.0]
    assert deviation[95.0] > 5 * deviation[55.0] and deviation[95.0] > 0.05
    assert rise[95.0] < 0.7 * design_m.rise_time_s


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_measurement_turns_the_heater_off_and_holds_the_integral(bad: float) -> None:
    c = linearizing_pi(default_model(), PAPER_GAINS, 3.5)
    v, z, _ = c(60.0, bad, [4.0])
    assert v == 0.0 and z[0] == 4.0
    v, z, _ = c(bad, 60.0, [4.0])
    assert v == 0.0 and z[0] == 4.0
