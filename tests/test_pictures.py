"""What the PNGs show: the error to target, curves on their axes, units, whole chips, honest spans."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from thermo_casadi.control import plots as control_plots
from thermo_casadi.model import default_model
from thermo_casadi.optimal import report as optimal_report
from thermo_casadi.optimal.limits import LimitOptions, transition_limit
from thermo_casadi.pcr import report as pcr_report
from thermo_casadi.robustness import report as robustness_report


@pytest.fixture
def figures(monkeypatch: pytest.MonkeyPatch) -> list:
    """The figures the plot functions would save, kept instead of written."""
    kept: list = []

    def keep(fig, path, dpi=120):
        kept.append(fig)
        return path

    for module in (pcr_report, optimal_report, robustness_report, control_plots):
        monkeypatch.setattr(module, "save_figure", keep)
    return kept


def _texts(fig) -> list[str]:
    out = [t.get_text() for t in fig.texts]
    for ax in fig.axes:
        out += [ax.get_title(), ax.get_xlabel(), ax.get_ylabel()]
        legend = ax.get_legend()
        if legend is not None:
            out += [t.get_text() for t in legend.get_texts()]
    return out


def _run_log(overshoot_c: float) -> dict[str, np.ndarray]:
    """A 55 -> 95 C step that overshoots by ``overshoot_c`` and settles."""
    t = np.arange(0.0, 20.0, 0.055)
    target = np.where(t < 5.0, 55.0, 95.0)
    after = np.clip(t - 5.0, 0.0, None)
    # a fast rise, then a bump peaking at overshoot_c one second after the step
    rise = 95.0 - 40.0 * np.exp(-after / 0.1) + overshoot_c * after * np.exp(1.0 - after)
    temperature = np.where(t < 5.0, 55.0, rise)
    return {
        "t_s": t,
        "setpoint_c": target,
        "target_c": target,
        "temperature_c": temperature,
        "voltage_v": np.full_like(t, 2.0),
    }


def test_compare_has_an_error_to_target_panel_where_a_1_c_overshoot_shows(figures, tmp_path) -> None:
    runs = [("good", _run_log(0.05)), ("overshoots", _run_log(1.0))]
    pcr_report.plot_comparison(runs, tmp_path / "compare.png")
    (fig,) = figures
    (err,) = [ax for ax in fig.axes if "error" in ax.get_ylabel()]
    lo, hi = err.get_ylim()
    assert hi - lo <= 4.0  # at a 30-100 C scale 1 C is a line's width; here a quarter of the panel or more
    assert "°C" in err.get_ylabel()
    lines = {line.get_label(): line for line in err.get_lines()}
    for name, log in runs:
        np.testing.assert_allclose(lines[name].get_ydata(), log["temperature_c"] - log["target_c"])
    # the overshooting run's peak error after the step is on the panel and near 1 C
    peak = np.max(lines["overshoots"].get_ydata()[lines["overshoots"].get_xdata() > 6.0])
    assert 0.8 < peak < hi


def test_limits_keeps_every_curve_on_its_axes_and_writes_degrees(figures, tmp_path) -> None:
    lim = transition_limit(default_model(), 55.0, 95.0, LimitOptions(continuous=False))
    optimal_report.plot_limits([lim], tmp_path / "limits.png", "t")
    (fig,) = figures
    temperature_axes = [ax for ax in fig.axes if ax.get_visible() and "temperature" in ax.get_ylabel()]
    assert temperature_axes
    for ax in temperature_axes:
        x0, x1 = ax.get_xlim()
        y0, y1 = ax.get_ylim()
        assert x1 >= lim.grid_exact.time_s  # the exact steady state's curve is whole
        for line in ax.get_lines():
            x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
            if x.size < 3:  # the vertical marker
                continue
            shown = y[(x >= x0) & (x <= x1)]
            assert np.all((shown >= y0) & (shown <= y1)), line.get_label()
    texts = _texts(fig)
    assert any("°C" in t for t in texts)
    assert not any("(C)" in t or "+-" in t for t in texts), texts


def test_robustness_histograms_count_whole_chips(figures, tmp_path) -> None:
    rng = np.random.default_rng(3)
    samples = [
        {
            "index": i,
            "overshoot_c": float(rng.uniform(0.1, 0.9)),
            "hold_error_c": float(rng.uniform(0.05, 0.2)),
            "hold_error_min_time_c": float(rng.uniform(0.1, 0.5)),
            "settling_ratio": float(rng.uniform(2.0, 3.0)),
            "cycle_time_s": 55.0,
            "in_spec": True,
            "status": "completed",
        }
        for i in range(7)
    ]
    payload = {
        "spec": {"max_overshoot_c": 0.8, "max_hold_error_c": 0.1, "hold_after_s": 3.0},
        "samples_run": 7,
        "in_spec": 7,
        "controller": {"label": "default"},
        "program": {"name": "p"},
    }
    from thermo_casadi.robustness.evaluate import Spec
    from thermo_casadi.robustness.stream import SampleWriter, tally_samples

    writer = SampleWriter(tmp_path / "samples.jsonl")
    writer.write(samples)
    tally = tally_samples(writer.finish(), Spec())
    robustness_report.plot_study(tmp_path / "r.png", payload, tally, traces=None, labels=[])
    (fig,) = figures
    hist_axes = [ax for ax in fig.axes if ax.get_ylabel() == "chips"]
    assert len(hist_axes) == 4
    for ax in hist_axes:
        ax.figure.canvas.draw()  # the locator picks its ticks at draw time
        ticks = [t for t in ax.get_yticks() if ax.get_ylim()[0] <= t <= ax.get_ylim()[1]]
        assert ticks and all(float(t).is_integer() for t in ticks), ticks
        assert "(C)" not in ax.get_xlabel()


def test_the_tradeoff_plot_does_not_make_a_flat_line_look_steep(figures, tmp_path) -> None:
    # the phase margin moved 70.65 .. 70.95 deg over the sweep: matplotlib alone spans 0.3 deg
    points = [
        SimpleNamespace(
            result=SimpleNamespace(options=SimpleNamespace(tau_s=tau), kc=0.2, ti_s=0.22),
            rise_time_s=2.5 * tau,
            overshoot=0.07,
            margins=SimpleNamespace(gain_margin=16.0 + tau, phase_margin_deg=pm, sensitivity_peak=1.074),
        )
        for tau, pm in ((0.18, 70.65), (0.2, 70.95), (0.22, 70.8))
    ]
    control_plots.plot_tau_tradeoff(points, tmp_path / "tradeoff.png")
    (fig,) = figures
    (phase,) = [ax for ax in fig.axes if "phase margin" in ax.get_ylabel()]
    (ms,) = [ax for ax in fig.axes if "sensitivity peak" in ax.get_ylabel()]
    assert np.diff(phase.get_ylim())[0] >= control_plots.MIN_SPAN_PHASE_DEG == 10.0
    assert np.diff(ms.get_ylim())[0] >= control_plots.MIN_SPAN_MS
