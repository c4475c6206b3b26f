"""The scripting API: open a board, run PCR programs on it.

::

    from thermo_casadi.session import Session
    from thermo_casadi.pcr.program import load_program

    with Session.open("sim") as s:                     # or "/dev/ttyUSB0"
        result = s.run(load_program("configs/pcr/paper_fig10.yaml"), out_dir="out/fig10")
    print(result.status, result.metrics["run"]["worst_overshoot_c"])

``Session.open("sim")`` (short for ``"sim://"``, see
:mod:`thermo_casadi.board.urlhandler.protocol_sim`) starts the simulated
board in-process, behind the real driver and protocol on a pseudo-terminal;
it runs lock-step (as fast as possible) unless ``realtime=True`` or the URL
says ``clock=realtime``. A hardware port always runs in real time.

``Session.open("tclab://")`` (or ``tclab:///dev/ttyACM0``, or the emulator
``tclabsim://?...``) opens a TCLab as the loop's board
(:class:`~thermo_casadi.board.tclab_loop.TCLabLoopBoard`): heater 1 in %,
T1 out, heater 2 held at ``heater2_pct``, sample time ``dt_s`` (1 s); the
runs take the input's name, unit and range and the sample time from the
board's :class:`~thermo_casadi.channels.Channels`.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .board.driver import DEFAULT_BAUDRATE, open_board
from .board.tclab_ports import is_tclab_device
from .channels import Channels, channels_of
from .deprecation import renamed_fields
from .model import HammersteinModel
from .packaged import shipped_file
from .pcr.program import Program
from .pcr.runfolder import RunFolderLock, new_run_folder
from .pcr.runner import RunResult, RunSettings, run_program
from .pcr.sequencer import ProgramSequencer
from .plant.platinum import cvd_resistance
from .runtime.loop import ControlLoop, Sample
from .runtime.prepare import PreparedController, prepare_controller
from .runtime.safety import SafetyLimits

#: A lock-step host may pause (compiling, plotting) longer than the board's
#: 0.5 s default watchdog, which runs on the wall clock; runs re-arm it.
LOCKSTEP_WATCHDOG_S = 5.0
#: Temperature assumed for the heater's resistance where a reading is missing.
DEFAULT_TEMPERATURE_C = 25.0


def _is_sim(device: str) -> bool:
    """An emulated board (``sim``, ``fw`` or their URLs): the plant, faults and clock options apply."""
    return device in ("sim", "fw") or device.lower().startswith(("sim://", "fw://"))


@renamed_fields({"v_max": "v_max_v"})
class Session:
    """A connection to one board, for running programs.

    Parameters
    ----------
    board
        An open :class:`~thermo_casadi.board.driver.Board`, or a TCLab's
        :class:`~thermo_casadi.board.tclab_loop.TCLabLoopBoard`.
    realtime
        Whether runs wait for each sample's deadline.
    description
        What the board is (device, plant), recorded in every run.yaml.
    """

    def __init__(self, board: Any, *, realtime: bool, description: dict[str, Any]) -> None:
        self.board = board
        self.realtime = realtime
        self.description = description
        self.loop: ControlLoop | None = None
        self._safety_from = "defaults"

    @classmethod
    def open(
        cls,
        device: str = "sim",
        *,
        plant: Any = None,
        faults: Any = None,
        realtime: bool | None = None,
        calibration: Any = None,
        baudrate: int = DEFAULT_BAUDRATE,
        dt_s: float | None = None,
        heater2_pct: float = 0.0,
    ) -> Session:
        """Open ``device`` (``"sim"``, ``"sim://?..."``, or a serial port / pyserial URL).

        Parameters
        ----------
        device
            ``"sim"`` / ``"sim://?plant=...&clock=..."`` for the built-in simulated board, else a port.
        plant, faults
            Simulated board only: plant and fault files or objects (see ``docs/board.md``).
        realtime
            Simulated board: real time (``True``) or lock-step (``False``); ``None``: the
            URL's clock, else lock-step. Hardware always runs in real time.
        calibration
            Calibration file or object (default: the simulated chip's, or built-in).
        baudrate
            Line speed of a real serial port (the AT89C2051 board at 11.0592 MHz runs 57600).
        dt_s
            A TCLab only: the sample time (default 1 s, at least 0.5 s); the DAQ board has its own.
        heater2_pct
            A TCLab only: heater 2, held over the runs, %.

        Raises
        ------
        ConfigError
            ``dt_s`` or ``heater2_pct`` for a DAQ board, a bad sample time, a lock-step TCLab
            emulator asked to run in real time.
        """
        if is_tclab_device(device):
            if plant is not None or faults is not None or calibration is not None:
                from .errors import ConfigError

                raise ConfigError(
                    f"{device}: plant, faults and calibration are the DAQ board's; a TCLab emulator "
                    "takes tclabsim://?plant=FILE (faults: in that file)"
                )
            return cls._open_tclab(device, realtime, dt_s, heater2_pct)
        if dt_s is not None or heater2_pct:
            from .errors import ConfigError

            raise ConfigError(
                f"{device}: --dt and --heater2 apply to a TCLab (tclab://, tclabsim://); "
                "the DAQ board has its own sample time and one heater"
            )
        clock = None if realtime is None else ("realtime" if realtime else "lockstep")
        board = open_board(
            device,
            plant=plant,
            faults=faults,
            clock=clock if _is_sim(device) else None,
            calibration=calibration,
            baudrate=baudrate,
        )
        assert board.info is not None  # open_board identifies the board
        description: dict[str, Any] = {"device": device, "board": dict(vars(board.info))}
        if board.simulator is not None:
            description["plant"] = board.simulator.config.to_dict()
        # a lock-step board answers one sample per exchange; everything else keeps wall time
        return cls(board, realtime=not board.info.lockstep, description=description)

    @classmethod
    def _open_tclab(
        cls, device: str, realtime: bool | None, dt_s: float | None, heater2_pct: float
    ) -> Session:
        """A TCLab: lock-step on a lock-step emulator, else real time."""
        from .board.tclab_loop import open_tclab_loop
        from .errors import ConfigError

        url = device
        if realtime is not None and device.lower().startswith("tclabsim://") and "clock=" not in device:
            # the emulator's clock from realtime=, as for sim:// (the URL's own clock wins)
            url += ("&" if "?" in device else "?") + f"clock={'realtime' if realtime else 'lockstep'}"
        board = open_tclab_loop(url, dt_s=1.0 if dt_s is None else dt_s, heater2_pct=heater2_pct)
        if realtime and board.lockstep:
            board.close()
            raise ConfigError(
                f"{device}: a lock-step emulator; for real time open tclabsim://?clock=realtime"
            )
        info = board.lab.info
        description: dict[str, Any] = {
            "device": device,
            "board": {"kind": "tclab", **({} if info is None else vars(info))},
            "heater2_pct": board.heater2_pct,
        }
        if board.lab.emulator is not None:
            description["plant"] = board.lab.emulator.params.to_dict()
        return cls(board, realtime=not board.lockstep, description=description)

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Heater off and close the board (idempotent)."""
        self.board.close()

    @property
    def channels(self) -> Channels:
        """The board's input and output, their units, its sample time."""
        return channels_of(self.board)

    @property
    def v_max_v(self) -> float:
        """The input's upper limit in its unit: the calibration's heater limit in V, 100 % on a TCLab."""
        return float(self.channels.input_max)

    @property
    def dt_s(self) -> float:
        """The sample time: the board's (the lock-step DAQ board's, else 0.055 s; a TCLab's ``dt_s``)."""
        return float(self.channels.dt_s)

    def prepare(
        self,
        controller: str | Path | None = None,
        *,
        law: str | None = None,
        model: HammersteinModel | None = None,
        workdir: str | Path | None = None,
        force: bool = False,
    ) -> PreparedController:
        """Build and compile a controller for this board (see :func:`prepare_controller`).

        Parameters
        ----------
        controller
            A controller name, ``gains.json``, ``NAME:gains.json`` or codegen folder.
        law
            Deprecated: the name for a ``controller`` path (write ``NAME:gains.json``).
        model
            Model for the controller (default: gains.json's, else paper model 4).
        workdir
            Folder for the generated code (default: a new temporary folder).

        Returns
        -------
        PreparedController
        """
        workdir = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="thermo_casadi_codegen_"))
        if controller in (None, "default") and law is None:  # the board's own default, if it ships one
            controller = self.default_controller()
        if model is not None and abs(model.dt_s - self.dt_s) > 1e-12:
            model = model.replace(dt_s=self.dt_s)
        return prepare_controller(
            controller, workdir, law=law, model=model, v_max_v=self.v_max_v, force=force
        )

    def default_controller(self) -> str | Path:
        """What ``--controller default`` runs here: the board's shipped gains.json if it names one.

        A board whose channels name a ``default_controller`` (a TCLab's tuned
        gains) gets it; any other gets the ``default`` preset, ITSE-tuned on the model.
        """
        shipped = self.channels.default_controller
        return "default" if shipped is None else shipped_file(shipped)

    def run(
        self,
        program: Program,
        controller: PreparedController | str | Path | None = None,
        *,
        law: str | None = None,
        model: HammersteinModel | None = None,
        out_dir: str | Path | None = None,
        final_hold_s: float | None = 10.0,
        fan_policy: str = "always_on",
        safety: SafetyLimits | None = None,
        on_sample: Callable[[Sample], None] | None = None,
        sequencer: ProgramSequencer | None = None,
        report_limits: bool = True,
        force: bool = False,
        safety_from: str | None = None,
        allow_targets_over_limit: bool = False,
        plots: bool = True,
        move_aside: bool = False,
    ) -> RunResult:
        """Run ``program`` and write the run folder ``out_dir``.

        The program's targets are checked against the host limits before
        anything else, and the folder is locked for the run (see
        :class:`~thermo_casadi.pcr.runfolder.RunFolderLock`).

        Parameters
        ----------
        program
            The PCR program.
        controller
            A :class:`PreparedController`, a controller name (``default``, ``paper``,
            ``mpc`` ...), a ``gains.json`` / ``NAME:gains.json``, a codegen folder, or
            ``None`` (``default``, tuned on ``model`` with the paper's settings).
        law
            Deprecated: the name for a ``controller`` path (write ``NAME:gains.json``).
        model
            Model for a controller built here (default: paper model 4).
        out_dir
            Run folder (default: a new ``out/runs/<UTC time>_<program name>``).
        final_hold_s
            How long to hold a final ``hold_s: 0`` step (``None``: until stopped).
        fan_policy
            ``always_on``, ``cooling`` or ``off``.
        safety
            Host interlock limits (default: the program's ``limits:``).
        on_sample
            Called after every sample (progress, GUI).
        sequencer
            A prepared sequencer to edit live (GUI).
        report_limits
            Compare each transition's settling time with the minimum time the
            controller's model allows (``min_time_s``, ``time_ratio`` in metrics.json).
        force
            Run gains that fail the closed-loop check (see :func:`prepare_controller`).
        safety_from
            Where ``safety`` came from (``"--max-c"``), recorded in run.yaml and named in messages.
        allow_targets_over_limit
            Skip the check of the targets against the trip limit: only to test
            the over-temperature interlock itself.
        plots
            Draw ``report.png`` (``False``: the log, events, ``run.yaml`` and
            ``metrics.json`` only).
        move_aside
            If ``out_dir`` holds a run, move it into ``<out_dir>.old-N`` first
            (``run --force``) instead of refusing; nothing is deleted.

        Raises
        ------
        ConfigError
            A target at or above the host trip limit, a folder another run
            holds or that holds a run (unless ``move_aside``), or a model /
            gains refused by the checks.
        """
        if safety is not None:
            origin = safety_from or "caller"
        else:
            safety, origin = self.safety_for(program)
        if not allow_targets_over_limit:
            program.check_against(safety, safety_from)  # before anything is switched on
        self._safety_from = origin
        out = Path(out_dir) if out_dir is not None else new_run_folder(program.name)
        lock = RunFolderLock(out, move_aside=move_aside)
        lock.acquire()  # one writer per folder, from the code generation on
        try:
            return self._prepare_and_run(
                program,
                controller,
                law,
                model,
                out,
                final_hold_s,
                fan_policy,
                safety,
                on_sample,
                sequencer,
                report_limits,
                force,
                plots,
            )
        finally:
            lock.release()

    def safety_for(self, program: Program) -> tuple[SafetyLimits, str]:
        """The host limits a run of ``program`` gets without ``safety=``, and where they come from.

        The program's ``limits:``; a program without any on a board with its
        own defaults (a TCLab's 70 C and minutes-long windows) gets the board's.
        """
        if program.safety == SafetyLimits() and self.channels.safety:
            return SafetyLimits().replace(**self.channels.safety), "board defaults"
        origin = "program limits" if program.safety != SafetyLimits() else "defaults"
        return program.safety, origin

    def _prepare_and_run(
        self,
        program: Program,
        controller: PreparedController | str | Path | None,
        law: str,
        model: HammersteinModel | None,
        out: Path,
        final_hold_s: float | None,
        fan_policy: str,
        safety: SafetyLimits,
        on_sample: Callable[[Sample], None] | None,
        sequencer: ProgramSequencer | None,
        report_limits: bool,
        force: bool,
        plots: bool = True,
    ) -> RunResult:
        """The body of :meth:`run`, with the folder locked."""
        prepared = (
            controller
            if isinstance(controller, PreparedController)
            else self.prepare(controller, law=law, model=model, workdir=out / "codegen", force=force)
        )
        ctl = prepared.controller
        settings = RunSettings(
            dt_s=self.dt_s,
            v_max_v=self.v_max_v,
            realtime=self.realtime,
            fan_policy=fan_policy,  # type: ignore[arg-type]
            final_hold_s=final_hold_s,
            safety=safety,
            heater_resistance_ohm=self._heater_resistance if self.board.calibration is not None else None,
            limits_model=ctl.model if report_limits else None,
            limits_basis=self._limits_basis(ctl) if report_limits else None,
            error_after_s=self.channels.error_after_s,
            plots=plots,
        )
        if not self.realtime:
            self.board.configure_watchdog(LOCKSTEP_WATCHDOG_S)
        self.board.heartbeat()  # clear a watchdog flag from the time spent preparing
        result = run_program(
            program,
            self.board,
            ctl,
            out,
            settings,
            metadata={
                **self.description,
                "controller": prepared.description,
                "software_version": __version__,
                "safety_limits": {"from": self._safety_from, **vars(safety)},
            },
            on_sample=on_sample,
            sequencer=sequencer,
            retries=lambda: self.board.stats.retries,
            loop_hook=self._keep_loop,
        )
        return result

    def _limits_basis(self, ctl: Any) -> Any:
        """Simulated board: a run's minimum times on the true plant, with the controller's preview."""
        simulator = getattr(self.board, "simulator", None)
        if simulator is None:
            return None  # a real chip: the controller's model (RunSettings.limits_model)
        from .mpc.controller import MpcController
        from .pcr.limits_basis import true_plant_basis

        if isinstance(ctl, MpcController):  # at sample k it sees the targets up to k + horizon + 1
            preview, hold_tol = int(ctl.settings.horizon) + 1, float(ctl.settings.hold_tol_c)
        else:
            preview, hold_tol = 0, 0.01
        return true_plant_basis(simulator.config, self.v_max_v, self.dt_s, preview, hold_tol)

    def _heater_resistance(self, temperature_c: np.ndarray) -> np.ndarray:
        """The Pt film is the heater too: its resistance at each temperature (calibration's CVD)."""
        cal = self.board.calibration
        t = np.nan_to_num(np.asarray(temperature_c, dtype=float), nan=DEFAULT_TEMPERATURE_C)
        return np.array([cvd_resistance(float(x), cal.r0_ohm, cal.a_per_c, cal.b_per_c2) for x in t.ravel()])

    def _keep_loop(self, loop: ControlLoop) -> None:
        self.loop = loop

    def stop(self, by: str = "request", interrupted: bool = False) -> bool:
        """Stop a running program at the next sample (thread-safe); the heater goes off.

        ``by`` and ``interrupted`` as in :meth:`~thermo_casadi.runtime.loop.ControlLoop.request_stop`.
        Returns whether a loop was there to stop.
        """
        if self.loop is None:
            return False
        self.loop.request_stop(by, interrupted)
        return True
