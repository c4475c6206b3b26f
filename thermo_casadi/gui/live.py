"""What the GUI does, without the window: a run in a worker thread, edited live.

:class:`LiveRun` owns the board session, the controllers and a run in a
background thread. The window (:mod:`.app`) only calls its methods and reads
:meth:`LiveRun.status` and :attr:`LiveRun.buffer`; every method is safe to
call from the GUI thread while the loop runs, and none of them waits for the
loop. Tests drive it headless on the lock-step board.
"""

from __future__ import annotations

import datetime as _dt
import threading
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..board.devices import device_channels
from ..channels import Channels
from ..control.law import Gains, build_controller
from ..control.presets import preset_options
from ..errors import ConfigError, ThermoCasadiError
from ..interfaces import Controller, ControlOutput, Preview
from ..model import HammersteinModel, default_model
from ..pcr.program import FlatStep, Program, load_program, program_from_dict, program_to_dict
from ..pcr.runner import RunResult
from ..pcr.sequencer import ProgramSequencer, sequencer_preview
from ..runtime.controllers import PiController
from ..runtime.loop import Sample
from ..runtime.prepare import PreparedController, compile_prepared, paper_tuned_gains, prepare_controller
from ..runtime.safety import SafetyLimits
from ..serialize import write_yaml
from ..session import Session
from .buffer import LiveBuffer

#: The controller choices of the GUI (anti-windup is a separate switch).
GUI_CONTROLLERS: tuple[str, ...] = ("default", "paper", "linear_pi", "mpc")


def default_gui_program() -> Program:
    """A program to start from when none is given: hold 55 C until edited or stopped."""
    return program_from_dict(
        {
            "name": "manual",
            "stages": [{"name": "manual", "steps": [{"name": "hold", "temperature_c": 55, "hold_s": 0}]}],
        }
    )


class SwitchableController:
    """The loop's controller: one of several compiled laws, switched bumplessly at a sample.

    A switch takes effect at the next sample, where the new law starts from
    the steady state of the measured temperature (its bumpless start), so
    the heater does not jump to zero or to an old integral.
    """

    def __init__(self, initial: Controller) -> None:
        self._active = initial
        self._pending: Controller | None = None
        self._lock = threading.Lock()
        self._last: tuple[float, float] | None = None

    @property
    def active(self) -> Controller:
        """The controller in use."""
        return self._active

    @property
    def model(self) -> HammersteinModel | None:
        """The active controller's model (for the run's time-to-limit report)."""
        return self._active.model

    def set_preview(self, preview: Preview | None) -> None:
        """Hand the preview to the active controller (a switch-in gets it from :class:`LiveRun`)."""
        self._active.set_preview(preview)

    def run_stats(self) -> dict[str, Any] | None:
        """The active controller's run statistics."""
        return self._active.run_stats()

    def switch(self, controller: Controller) -> None:
        """Use ``controller`` from the next sample on (thread-safe)."""
        with self._lock:
            self._pending = controller

    def reset(self, temperature_c: float, setpoint_c: float) -> None:
        """Bumpless start of the active law."""
        self._active.reset(temperature_c, setpoint_c)

    def step(self, setpoint_c: float, temperature_c: float) -> ControlOutput:
        """One sample of the active law (after a pending switch)."""
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is not None and pending is not self._active:
            pending.reset(temperature_c, setpoint_c)
            self._active = pending
        return self._active.step(setpoint_c, temperature_c)


@dataclass
class Tuning:
    """The tuning the user has chosen."""

    controller: str = "default"
    anti_windup: bool = True
    kc: float | None = None
    ti_s: float | None = None


class LiveRun:
    """A board, its controllers and one run at a time, for the GUI.

    Parameters
    ----------
    device
        ``"sim"`` or a serial port.
    plant, faults
        Simulated board only.
    realtime
        Real time (the GUI's default) or lock-step (tests).
    model
        Model the controllers use (default: paper model 4).
    out_root
        Each run writes a folder ``out_root/<time stamp>`` like ``thermo-casadi run``.
    program
        Initial schedule (default: hold 55 C).
    plots
        Draw each run's ``report.png`` when it ends (``False``: the rest of the folder only).
    dt_s, heater2_pct
        A TCLab only: the sample time (1 s) and heater 2, held (0 %).
    gains
        PI gains to start from (a ``gains.json``'s); ``None``: ITSE-tuned on the model.
    law_options
        Controller options the gains are meant with (a ``gains.json``'s ``reference_tau_s``,
        ``discretisation``), applied to every PI preset.
    """

    def __init__(
        self,
        device: str = "sim",
        *,
        plant: Any = None,
        faults: Any = None,
        realtime: bool = True,
        model: HammersteinModel | None = None,
        out_root: str | Path = "out/gui",
        program: Program | None = None,
        plots: bool = True,
        dt_s: float | None = None,
        heater2_pct: float = 0.0,
        gains: Gains | None = None,
        law_options: dict[str, Any] | None = None,
    ) -> None:
        self.device = device
        self.plots = plots
        self._open_args: dict[str, Any] = {"plant": plant, "faults": faults, "realtime": realtime}
        if dt_s is not None:  # a TCLab's; the DAQ board refuses them in one line
            self._open_args["dt_s"] = dt_s
        if heater2_pct:
            self._open_args["heater2_pct"] = heater2_pct
        self._dt_s = dt_s
        self.model = model or default_model()
        self.out_root = Path(out_root)
        self.program = program or default_gui_program()
        self.buffer = LiveBuffer()
        self.session: Session | None = None
        self.sequencer: ProgramSequencer | None = None
        self.tuning = Tuning() if gains is None else Tuning(kc=gains.kc, ti_s=gains.ti_s)
        self._gains: Gains | None = None
        self._law_options = dict(law_options or {})
        self._compiled: dict[tuple[str, bool], PreparedController] = {}
        self._switch: SwitchableController | None = None
        self._thread: threading.Thread | None = None
        self._result: RunResult | None = None
        self._error: str | None = None
        self._fan: bool | None = None
        self.run_dir: Path | None = None

    # -- connection and controllers ----------------------------------------------
    def connect(self) -> None:
        """Open the board (idempotent)."""
        if self.session is None:
            self.session = Session.open(self.device, **self._open_args)
            if abs(self.model.dt_s - self.session.dt_s) > 1e-12:
                self.model = self.model.replace(dt_s=self.session.dt_s)
                self._gains = None  # tuned for the other sample time

    @property
    def channels(self) -> Channels:
        """The board's channels (names, units, sample time): the open board's, else the device's to be."""
        if self.session is not None:
            return self.session.channels
        return device_channels(self.device, self._dt_s)

    def gains(self) -> Gains:
        """The PI gains the GUI's PI laws use: the user's, else ITSE-tuned on the model (paper settings).

        Tuned once (a fraction of a second) and cached, so the window can show
        them in its gain fields before the first run; not tuned when the user
        gave both (``gains=``, a TCLab's ``gains.json``).
        """
        if self.tuning.kc and self.tuning.ti_s:
            return Gains(self.tuning.kc, self.tuning.ti_s)
        tuned = self._tuned_gains()
        return Gains(self.tuning.kc or tuned.kc, self.tuning.ti_s or tuned.ti_s)

    def _tuned_gains(self) -> Gains:
        if self._gains is None:
            self._gains = paper_tuned_gains(self.model)
        return self._gains

    def _controller(self, name: str, anti_windup: bool) -> PreparedController:
        """Compiled law for a choice, built once and cached."""
        key = (name, anti_windup or name == "mpc")  # the MPC has no integral to wind up
        if key not in self._compiled:
            assert self.session is not None  # connect() comes first
            if name == "mpc":
                self._compiled[key] = prepare_controller(
                    "mpc",
                    self.out_root / "codegen" / "mpc",
                    model=self.model,
                    v_max_v=self.session.v_max_v,
                )
                return self._compiled[key]
            options = preset_options(name, **self._law_options)
            if not anti_windup:
                options = replace(options, anti_windup="none", name=f"{options.name}_naw")
            # tuned on the model once, unless the user gave both gains; the user's are applied by retune
            given = self.tuning.kc and self.tuning.ti_s
            base = self.gains() if given else self._tuned_gains()
            ctl = build_controller(self.model, base, self.session.v_max_v, options)
            workdir = self.out_root / "codegen" / options.name
            self._compiled[key] = compile_prepared(ctl, workdir, name, {"gui": True})
        return self._compiled[key]

    def set_tuning(
        self,
        controller: str | None = None,
        anti_windup: bool | None = None,
        kc: float | None = None,
        ti_s: float | None = None,
    ) -> None:
        """Change controller, anti-windup or gains; applied bumplessly at the next sample if running.

        Raises
        ------
        ConfigError
            Unknown controller or non-positive gains.
        """
        if controller is not None and controller not in GUI_CONTROLLERS:
            raise ConfigError(f"controller = {controller!r}: expected one of {', '.join(GUI_CONTROLLERS)}")
        t = self.tuning
        self.tuning = Tuning(
            controller=controller if controller is not None else t.controller,
            anti_windup=anti_windup if anti_windup is not None else t.anti_windup,
            kc=kc if kc is not None else t.kc,
            ti_s=ti_s if ti_s is not None else t.ti_s,
        )
        if self._switch is not None:
            self._switch.switch(self._current_law())

    def _current_law(self) -> Controller:
        prepared = self._controller(self.tuning.controller, self.tuning.anti_windup)
        law = prepared.controller
        if self.sequencer is not None:  # the MPC sees the schedule ahead; a PI ignores it
            law.set_preview(sequencer_preview(self.sequencer, self.model.dt_s))
        if not isinstance(law, PiController):  # the MPC has no PI gains
            return law
        if self.tuning.kc is not None or self.tuning.ti_s is not None:
            kc, ti = law.gains
            law.retune(self.tuning.kc or kc, self.tuning.ti_s or ti)
        return law

    # -- the run -----------------------------------------------------------------
    @property
    def running(self) -> bool:
        """Whether a run is in progress."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> Path:
        """Start the schedule from its first step in a worker thread; returns the run folder.

        Raises
        ------
        ThermoCasadiError
            If a run is already going, or the board cannot be opened.
        """
        if self.running:
            raise ThermoCasadiError("a run is already in progress: stop it first")
        self.connect()
        self.sequencer = ProgramSequencer(self.program, final_hold_s=None, auto_resume=False)
        law = self._current_law()
        self._switch = SwitchableController(law)
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S-%f")
        self.run_dir = self.out_root / stamp
        self.buffer.clear()
        self._result, self._error = None, None
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self._thread.start()
        return self.run_dir

    def _run(self) -> None:
        assert self.session is not None and self._switch is not None and self.run_dir is not None
        prepared = self._controller(self.tuning.controller, self.tuning.anti_windup)
        as_run = PreparedController(self._switch, prepared.description)  # type: ignore[arg-type]
        try:
            self._result = self.session.run(
                self.program,
                as_run,
                out_dir=self.run_dir,
                final_hold_s=None,
                on_sample=self._on_sample,
                sequencer=self.sequencer,
                plots=self.plots,
            )
        except Exception as exc:  # shown in the status line; the loop already made the heater safe
            self._error = f"{type(exc).__name__}: {exc}"

    def _on_sample(self, sample: Sample) -> None:
        """Loop thread: O(1), never blocks on the GUI."""
        self.buffer.append(
            sample.t_s,
            sample.command.setpoint_c,
            sample.temperature_c,
            sample.output.voltage_v,
            sample.output.q,
        )
        loop = self.session.loop if self.session else None
        if loop is not None and loop.fan_override != self._fan:
            loop.fan_override = self._fan

    def stop(self, timeout_s: float | None = None) -> RunResult | None:
        """Stop at the next sample, heater off; wait for the run folder to be written.

        Parameters
        ----------
        timeout_s
            Longest wait for the folder (metrics, report) in s; ``None``: until
            written (seconds on a slow machine), ``0``: do not wait (the
            window's Stop button). The heater is off after the next sample
            either way.

        Returns
        -------
        RunResult or None
            The finished run, or ``None`` while it is still being written.
        """
        if self.session is not None:
            self.session.stop()
        if self._thread is not None:
            self._thread.join(timeout_s)
        return self._result

    def emergency_stop(self) -> None:
        """Heater off at the next sample (within one sample period), without waiting."""
        if self.session is not None:
            self.session.stop()

    def set_fan(self, on: bool | None) -> None:
        """Force the fan on/off (``None``: the run's fan policy)."""
        self._fan = on

    def close(self) -> None:
        """Stop any run and close the board (heater off)."""
        self.stop()
        if self.session is not None:
            self.session.close()
            self.session = None

    # -- the schedule --------------------------------------------------------------
    def steps(self) -> list[FlatStep]:
        """The step list (live while running)."""
        return self.sequencer.steps if self.running and self.sequencer else self.program.flatten()

    def current_step(self) -> int | None:
        """Index of the running step."""
        return self.sequencer.index if self.running and self.sequencer else None

    def edit_steps(self, rows: list[tuple[float, float]], start: int = 0) -> None:
        """Replace the steps from ``start`` on with ``(temperature_c, hold_s)`` rows.

        While running, only steps after the current one may change. The
        edited schedule becomes the program that is saved or restarted.

        Raises
        ------
        ConfigError
            Temperatures outside the program's limits, too close to the host's
            trip limit (``limits.max_temperature_c``), or negative holds.
        """
        steps = self.steps()
        if self.running and self.sequencer is not None and start <= self.sequencer.index:
            raise ConfigError(f"step {start} has already started; edit steps after {self.sequencer.index}")
        kept = [
            {"name": s.name, "temperature_c": s.temperature_c, "hold_s": s.hold_s}
            for s in steps[:start]
            if s.pause is None
        ]
        new = [
            {"name": f"step {start + i + 1}", "temperature_c": float(t), "hold_s": float(h)}
            for i, (t, h) in enumerate(rows)
        ]
        program = program_from_dict(
            {
                "name": self.program.name,
                "hold_band_c": self.program.hold_band_c,
                "limits": {
                    "min_c": self.program.min_c,
                    "max_c": self.program.max_c,
                    **vars(self.program.safety),
                },
                "stages": [{"name": "schedule", "steps": kept + new}],
            },
            source="GUI schedule",
        )
        # an edited target is checked against the host trip limit like a program's, before it runs
        program.check_against(self._safety(program))
        if self.running and self.sequencer is not None:
            self.sequencer.set_steps(program.flatten()[start:])
        self.program = program

    def _safety(self, program: Program | None = None) -> SafetyLimits:
        """The host limits a run of ``program`` (default: the schedule) gets on this board."""
        program = program or self.program
        if self.session is None:
            return program.safety
        return self.session.safety_for(program)[0]

    def jump_to(self, index: int) -> None:
        """Go to step ``index`` now."""
        if self.running and self.sequencer is not None:
            self.sequencer.jump_to(index)

    def pause(self) -> None:
        """Hold the current set point and stop the hold timer."""
        if self.sequencer is not None:
            self.sequencer.freeze()

    def resume(self) -> None:
        """Continue after :meth:`pause` or a pause step."""
        if self.sequencer is not None:
            self.sequencer.resume()

    def load_program(self, path: str | Path) -> None:
        """Load a program YAML as the schedule (not while running)."""
        if self.running:
            raise ThermoCasadiError("stop the run before loading another program")
        self.program = load_program(path)

    def save_program(self, path: str | Path) -> Path:
        """Save the schedule as a program YAML."""
        return write_yaml(path, program_to_dict(self.program))

    # -- what the window shows ---------------------------------------------------------
    def status(self) -> dict[str, Any]:
        """Connection, run state, trip, current values and loop timing, for the status line."""
        latest = self.buffer.latest()
        result = self._result
        loop = self.session.loop if self.session else None
        out: dict[str, Any] = {
            "connected": self.session is not None,
            "device": self.device,
            "running": self.running,
            "state": "running" if self.running else (result.status if result else "idle"),
            "trip": None,
            "error": self._error,
            "latest": latest,
            "controller": self.tuning.controller,
            "gains": self._switch.active.gains
            if self._switch and isinstance(self._switch.active, PiController)
            else None,
            "step": self.current_step(),
            "hold_remaining_s": self.sequencer.hold_remaining_s()
            if self.sequencer and self.running
            else None,
            "run_dir": str(self.run_dir) if self.run_dir else None,
            "overruns": None,
            "jitter_p99_ms": None,
            "frozen": bool(self.sequencer and self.sequencer.frozen),
            "trip_above_c": self._safety().max_temperature_c,  # the host limit runs use
        }
        if result is not None:
            if result.loop.trip_reason:
                out["trip"] = f"{result.loop.trip_reason}: {result.loop.trip_detail}"
            out["overruns"] = result.loop.timing.get("overruns")
            out["jitter_p99_ms"] = (result.loop.timing.get("lateness_ms") or {}).get("p99")
        elif loop is not None:
            out["overruns"] = loop.live["overruns"]
            out["jitter_p99_ms"] = None
            out["late_ms"] = loop.live["late_ms"]
            out["worst_late_ms"] = loop.live["worst_late_ms"]
        return out
