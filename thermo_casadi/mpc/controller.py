"""The model predictive controller: estimator + QP in q + inverse nonlinearity, loop-compatible.

Each sample (the :class:`~thermo_casadi.interfaces.Controller` Protocol):

1. the Kalman filter takes the measured temperature (state + input disturbance);
2. the reference for the next ``N`` samples comes from the preview (the PCR
   program's coming targets), or is the constant set point without one;
3. the state is carried one sample ahead with the command already in flight
   (the loop applies a command one exchange after the measurement);
4. the controller sets the soft output bands: stay within ``hold_tol_c`` of
   the current target until the previewed change, and do not pass a new
   target by more than ``overshoot_tol_c``;
5. the QP gives ``q_0 .. q_{N-1}``; ``q_0`` is applied as ``v = sqrt(u(q_0))``
   (the polynomial inverse), and the filter is told the ``q`` it will see.

**Preview.** Pass ``preview=`` to the constructor or call
:meth:`MpcController.set_preview` with a callable ``preview(n) -> list`` of
the targets of the current and the next ``n - 1`` samples (index 0 = the
sample being controlled). A PCR run gives it the program's
(:func:`~thermo_casadi.pcr.sequencer.sequencer_preview`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CodegenError
from ..interfaces import ControlOutput, Preview
from ..model import HammersteinModel
from ..optimal.inverse import q_max, v_of_q
from .codegen import CompiledFunction, compile_function
from .estimator import DisturbanceKalmanFilter
from .qp import FREE, MpcQp
from .settings import MpcSettings


def solve_time_stats(times_s: Sequence[float]) -> dict[str, float | int | None]:
    """Median, p99 and max of solve times, in ms."""
    if not times_s:
        return {"count": 0, "median_ms": None, "p99_ms": None, "max_ms": None}
    arr = np.asarray(times_s) * 1e3
    return {
        "count": int(arr.size),
        "median_ms": float(np.median(arr)),
        "p99_ms": float(np.percentile(arr, 99)),
        "max_ms": float(arr.max()),
    }


class MpcController:
    """Offset-free MPC of a Hammerstein model with preview of the set point program.

    Parameters
    ----------
    model
        The controller's model (identified, or a paper model).
    settings
        Horizon, weights, estimator tuning, solver, codegen (see :class:`MpcSettings`).
    preview
        ``preview(n) -> targets`` of the current and the next ``n - 1``
        samples; ``None``: hold the set point over the horizon.
    codegen_dir
        Folder for the generated C and library when ``settings.codegen``
        (default: ``out/mpc_codegen``).
    on_notice
        Receives announcements (e.g. the fallback to CasADi when there is no compiler).
    """

    def __init__(
        self,
        model: HammersteinModel,
        settings: MpcSettings | None = None,
        *,
        preview: Preview | None = None,
        codegen_dir: str | Path | None = None,
        on_notice: Callable[[str], None] | None = None,
    ) -> None:
        self.model = model
        self._power = model.structure.input == "power"
        self.settings = settings or MpcSettings()
        s = self.settings
        self.qp = MpcQp(model, s)
        self.filter = DisturbanceKalmanFilter(
            model, s.disturbance, s.noise_c, s.disturbance_rate, s.state_noise_c
        )  # type: ignore[arg-type]
        self._preview = preview
        self._notice = on_notice or (lambda msg: None)
        self._compiled: CompiledFunction | None = None
        self.backend = f"casadi:{s.solver}"
        if s.codegen:
            try:
                self._compiled = compile_function(self.qp.step, Path(codegen_dir or "out/mpc_codegen"))
                self.backend = f"c:{s.solver}"
            except CodegenError as exc:
                self._notice(f"MPC: generated C unavailable ({exc}); using the CasADi function instead")
        N = s.horizon
        self._z = np.zeros(N + 1)
        self._lam_x = np.zeros(N + 1)
        self._lam_a = np.zeros(2 * N)
        self.q_prev = 0.0
        #: the model's dead time: commands travel this many samples more before they act
        self.delay = model.structure.delay
        #: commands computed but not yet acting on the linear part, oldest first
        self.pending = [0.0] * (1 + self.delay)
        self._r1: float | None = None
        self.solve_times: list[float] = []
        self.failures = 0
        self.max_slack_c = 0.0
        self.last_prediction: np.ndarray | None = None
        # the first call loads the solver plugin (~0.2 s): do it now, not in the loop
        self.qp.solve(np.zeros(self.qp.layout.size), self._z, self._lam_x, self._lam_a)

    # -- preview -------------------------------------------------------------------
    def set_preview(self, preview: Preview | None) -> None:
        """Give (or remove) the preview of coming targets; see the module docstring."""
        self._preview = preview

    def _references(self, setpoint_c: float) -> tuple[float, np.ndarray]:
        """``(target now, targets of samples k+2+d .. k+N+1+d)``; also sets ``_r1`` (sample k+1+d).

        ``d`` is the model's dead time: the plan starts where the new command can act.
        """
        N, d = self.settings.horizon, self.delay
        self._r1 = None
        if self._preview is not None:
            ahead = [float(x) for x in self._preview(N + 2 + d)]
            if len(ahead) == N + 2 + d and abs(ahead[0] - setpoint_c) <= 1e-9:
                self._r1 = ahead[1 + d]
                return ahead[0], np.asarray(ahead[2 + d :])
            # a ramping set point or a stale preview: trust the set point
        return float(setpoint_c), np.full(N, float(setpoint_c))

    def _bands(self, r0: float, r: np.ndarray, y_now: float) -> tuple[np.ndarray, np.ndarray]:
        s = self.settings
        lo = np.full(r.size, -FREE)
        hi = np.full(r.size, FREE)
        change = np.flatnonzero(np.abs(r - r0) > 1e-9)
        j_change = int(change[0]) if change.size else r.size
        if j_change < r.size and abs(y_now - r0) <= 4 * s.hold_tol_c:
            # holding and the program moves on soon: stay on this hold until it does
            lo[:j_change] = r0 - s.hold_tol_c
            hi[:j_change] = r0 + s.hold_tol_c
        # no overshoot of any target in the direction of its step
        start, level, prev = 0, r0, y_now
        bounds = [*np.flatnonzero(np.abs(np.diff(np.concatenate([[r0], r]))) > 1e-9), r.size]
        for end in bounds:
            seg = slice(start, end)
            if end > start:
                level = r[start]
                if level > prev + s.overshoot_tol_c:
                    hi[seg] = np.minimum(hi[seg], level + s.overshoot_tol_c)
                elif level < prev - s.overshoot_tol_c:
                    lo[seg] = np.maximum(lo[seg], level - s.overshoot_tol_c)
                prev = level
            start = end
        return lo, hi

    # -- the controller protocol ----------------------------------------------------
    def reset(self, temperature_c: float, setpoint_c: float) -> None:
        """Bumpless start: the filter assumes the chip is at rest at ``temperature_c``.

        The loop's first exchange applies 0 V, so the heater command in flight is 0;
        with a dead time, the commands still travelling are taken as the ones that
        held ``temperature_c``.
        """
        self.filter.reset(temperature_c)
        q_rest = max(0.0, (temperature_c - self.model.ambient_c) / self.model.dc_gain())
        self.pending = [q_rest] * self.delay + [0.0]
        self.q_prev = 0.0
        self._z[:] = max(0.0, (temperature_c - self.model.ambient_c) / self.model.dc_gain())
        self._z[-1] = 0.0
        self._lam_x[:] = 0.0
        self._lam_a[:] = 0.0

    def step(self, setpoint_c: float, temperature_c: float) -> ControlOutput:
        """Heater voltage for the next exchange.

        Timing (see :mod:`thermo_casadi.runtime.loop`): ``temperature_c`` is
        ``y_k``, measured as the previous command starts to act over
        ``[t_k, t_k+1]``; the command computed now acts over ``[t_k+1, t_k+2]``.
        So the filter's estimate is carried one sample ahead with the command
        in flight, and the QP plans from ``x_k+1`` against the targets of
        samples ``k+2 ..``. With a model dead time of ``d`` samples the
        estimate is carried ``1 + d`` samples ahead through every command
        still travelling (a Smith predictor) and the targets move ``d`` on.
        """
        x_k, delta = self.filter.update(float(temperature_c))
        gain = self.settings.disturbance == "gain"
        # the QP plans in the q the plant feels: q_eff = (1 + theta) q, or q + d
        scale, d = (1.0 + delta, 0.0) if gain else (1.0, delta)
        x = x_k
        for q_old in self.pending:  # through every command not yet acting, oldest first
            x = self.filter.Ad @ x + self.filter.Bd * (scale * q_old + d)
        r_now, r = self._references(setpoint_c)
        y_next = float(self.filter.C[: self.filter.n] @ x) + self.model.ambient_c
        r0 = r_now if self._r1 is None else self._r1
        lo, hi = self._bands(r0, r, y_next)
        w = np.ones(r.size)
        # a power model's heater limit falls as the film heats: the limit over the acting sample, at
        # its mid temperature (the film heats during it; 1/R there is the sample's mean to 2nd order)
        q_top = self.qp.q_max
        if self._power:
            q_top = q_max(self.model, self.settings.v_max_v, y_next)
            q_top = q_max(
                self.model, self.settings.v_max_v, self._mid_temperature(x, y_next, scale * q_top + d)
            )
        params = self.qp.layout.pack(x, d, scale * self.pending[-1], scale * q_top, r, w, lo, hi)
        # warm start: last plan shifted by one sample
        x0 = np.concatenate([self._z[1:-1], self._z[-2:-1], [0.0]])
        t0 = time.perf_counter()
        if self._compiled is not None:
            (z, lam_x, lam_a), status = self._compiled.call(params, x0, self._lam_x, self._lam_a)
            ok = status == 0 and bool(np.all(np.isfinite(z)))
        else:
            z, lam_x, lam_a, ok = self.qp.solve(params, x0, self._lam_x, self._lam_a)
        self.solve_times.append(time.perf_counter() - t0)
        if not ok or not np.all(np.isfinite(z)):
            # follow the last plan; the filter still sees what is applied
            self.failures += 1
            z = np.concatenate([self._z[1:], [0.0]])
            lam_x, lam_a = np.zeros_like(self._lam_x), np.zeros_like(self._lam_a)
        self._z, self._lam_x, self._lam_a = z, lam_x, lam_a
        self.max_slack_c = max(self.max_slack_c, float(z[-1]))
        q = min(max(float(z[0]) / scale, 0.0), q_top)
        if self._power:  # exact: v = sqrt(P R(T) / 1000) at the film's mean over the acting sample
            y_act = self._mid_temperature(x, y_next, scale * q + d)
            v = v_of_q(self.model, q, self.settings.v_max_v, y_act)
            q_new = float(self.model.q_of_v(self.model.require_film().power_mw(v, y_act)))
        else:
            v = v_of_q(self.model, q, self.settings.v_max_v)
            q_new = float(self.model.q_of_v(v))
        self.filter.predict(self.pending[0])  # the oldest command acts over [k, k+1]
        self.q_prev = self.pending[-1]
        self.pending = [*self.pending[1:], q_new]
        self.last_prediction = self.qp.predict(x, d, z[:-1])
        tol = 1e-6 * max(1.0, q_top)
        saturated = 1 if q >= q_top - tol else (-1 if q <= tol else 0)
        return ControlOutput(voltage_v=v, q=q_new, integral=delta, saturated=saturated)

    def _mid_temperature(self, x: np.ndarray, y_start: float, q_eff: float) -> float:
        """Film temperature halfway through the sample the command acts over (``x``: state at its start)."""
        f = self.filter
        y_end = float(f.C[: f.n] @ (f.Ad @ x + f.Bd * q_eff)) + self.model.ambient_c
        return 0.5 * (y_start + y_end)

    # -- statistics ---------------------------------------------------------------------
    def run_stats(self) -> dict[str, Any]:
        """The Protocol's run statistics: :meth:`solve_stats`."""
        return self.solve_stats()

    def solve_stats(self) -> dict[str, Any]:
        """Solve-time statistics (median/p99/max in ms), backend, failures, largest band slack."""
        return {
            "backend": self.backend,
            "horizon": self.settings.horizon,
            **solve_time_stats(self.solve_times),
            "failures": self.failures,
            "max_band_slack_c": self.max_slack_c,
        }

    def describe(self) -> dict[str, Any]:
        """Settings and estimator gains, for ``run.yaml``."""
        return {
            "kind": "mpc",
            "model": self.model.name,
            "settings": self.settings,
            "weight_scale": self.qp.weight_scale,
            "kalman_gain_at_55c": self.filter.stationary_gain(
                (55.0 - self.model.ambient_c) / self.model.dc_gain()
            ),
            "backend": self.backend,
        }

    def close(self) -> None:
        """Unload the generated library, if any."""
        if self._compiled is not None:
            self._compiled.close()
            self._compiled = None
            self.backend = f"casadi:{self.settings.solver}"


__all__ = ["MpcController", "Preview", "solve_time_stats"]
