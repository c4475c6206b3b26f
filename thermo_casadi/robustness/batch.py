"""In-process batch simulation: one controller, one program, many chips, no pty and no bytes.

Per sample ``k`` every chip goes through what the lock-step path
(:class:`~thermo_casadi.runtime.loop.ControlLoop` over the driver, the
protocol and the simulated board's :class:`~thermo_casadi.board.simulated.Firmware`)
does for one chip, in the same order:

1. the "set DAC then read ADC" exchange: the voltage computed at ``k - 1``
   is quantised to the 12-bit DAC by the host calibration, the board's
   over-temperature latch is checked, the 16-bit ADC converts the true
   temperature plus the chip's Gaussian noise (its own stream, drawn by
   :mod:`thermo_casadi.board.noise` as the board draws it), then the plant advances one sample under
   the DAC voltage through the supply (quadratic term, limit): the
   one-sample loop delay;
2. the host converts the code back with the chip's calibration and checks
   its interlocks (over temperature with debounce, non-finite reading,
   impossible rate of change, the board's latch);
3. the sequencer gives the set point (:class:`.sequencer.BatchSequencer`);
4. the controller law — the same ``casadi.Function`` that is generated as C
   for the loop — is evaluated for all chips at once (``Function.map``);
5. the fan policy of the loop, and one row per chip is kept.

:func:`simulate_batch` runs these steps in one compiled C loop
(:mod:`.compiled`) when a C compiler is there, and in
the numpy loop of this module otherwise (``engine=``); both give the same logs.

Not simulated (a batch has no line and no faults): line faults, the
watchdog, and the "cannot control" runaway interlock (it needs a detached
heater or a dead supply). A chip whose interlock fires stops there with
status ``tripped``, its log ending at the sample before, as in the loop.
"""

from __future__ import annotations

import math
import operator
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import casadi as ca
import numpy as np

from ..board.calibration import Calibration
from ..board.noise import BLOCK as NOISE_BLOCK
from ..board.noise import gauss_block, mersenne_twister
from ..board.simconfig import SimConfig
from ..cache import private_tempdir
from ..control.law import ControlLaw
from ..errors import ConfigError
from ..pcr.program import Program
from ..runtime.loop import FAN_POLICIES, fan_wanted
from ..runtime.safety import SafetyLimits
from .columns import BATCH_COLUMNS
from .plants import BatchPlant, HammersteinBatch, NetworkBatch
from .sequencer import BatchSequencer

#: Columns the figures of a chip need (:func:`~thermo_casadi.robustness.evaluate.chip_figures`).
FIGURE_COLUMNS = ("t_s", "target_c", "temperature_c", "voltage_v")


class BatchColumns(Mapping[str, np.ndarray]):
    """Column name -> ``(K, N)`` array of a batch's logs, NaN past each chip's end; made on first access.

    The loop keeps some columns (``kept``: ``(K', N)`` arrays, ``K' >= K``, valid
    up to each chip's row count); ``t_s``, ``target_c``, ``voltage_v`` and ``fan``
    are functions of others and are made from them only when asked for,
    with the loop's own arithmetic (``k * dt``, the step's target, ``dac x
    volts per code``, the fan policy).

    Parameters
    ----------
    kept
        The columns the loop wrote.
    rows
        Samples per chip.
    names
        The columns of this log (kept ones and ones made from them).
    derive
        What the derived columns need: ``dt``, ``targets`` (per step), ``volts_per_code``, ``fan_policy``.
    """

    def __init__(
        self, kept: dict[str, np.ndarray], rows: np.ndarray, names: Sequence[str], derive: dict[str, Any]
    ) -> None:
        self.kept, self.rows, self.names = kept, rows, tuple(names)
        self.derive = derive
        self._full: dict[str, np.ndarray] = {}

    def __iter__(self) -> Any:
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.names:
            raise KeyError(name)
        col = self._full.get(name)
        if col is None:
            k = int(self.rows.max()) if self.rows.size else 0
            index = np.broadcast_to(np.arange(k)[:, None], (k, self.rows.size))
            past = index >= self.rows[None, :]  # rows the loop did not write: 0 while deriving, then NaN
            col = np.array(
                self._column(name, lambda c: np.where(past, 0.0, self.kept[c][:k]), index), dtype=float
            )
            col[past] = np.nan
            self._full[name] = col
        return col

    def chip(self, i: int) -> dict[str, np.ndarray]:
        """Chip ``i``'s columns, each of its own length (only chip ``i``'s rows are read)."""
        k = int(self.rows[i])
        return {
            name: np.array(self._column(name, lambda c: self.kept[c][:k, i], np.arange(k)), dtype=float)
            for name in self.names
        }

    def _column(self, name: str, get: Any, index: np.ndarray) -> np.ndarray:
        if name in self.kept:
            return get(name)
        d = self.derive
        if name == "t_s":
            return index * d["dt"]
        if name == "target_c":
            return np.asarray(d["targets"])[get("step").astype(np.int64)]
        if name == "voltage_v":
            return get("dac_code") * d["volts_per_code"]
        if name == "fan":
            return np.asarray(
                fan_wanted(d["fan_policy"], get("setpoint_c"), get("temperature_c")), dtype=float
            )
        raise KeyError(name)


#: Columns :class:`BatchColumns` makes from others, and the kept ones each needs.
DERIVED = {
    "t_s": (),
    "target_c": ("step",),
    "voltage_v": ("dac_code",),
    "fan": ("setpoint_c", "temperature_c"),
}


def kept_columns(names: Sequence[str]) -> tuple[str, ...]:
    """The columns a loop must write so that ``names`` can be made (in :data:`BATCH_COLUMNS`' order)."""
    need = set()
    for name in names:
        need.update(DERIVED.get(name, (name,)))
    return tuple(c for c in BATCH_COLUMNS if c in need)


@dataclass(frozen=True)
class BatchResult:
    """Logs of every chip of a batch.

    Attributes
    ----------
    columns
        Column name -> array ``(K, N)``: ``K`` samples (the longest run), ``N`` chips;
        rows past a chip's end are NaN (a :class:`BatchColumns`: made on first access).
    rows
        Samples logged per chip, shape ``(N,)``.
    status
        ``completed`` or ``tripped`` per chip.
    trip_reason, trip_detail
        Interlock reason and text per chip (``None`` if it completed).
    lane_rows
        Samples per chip that the compiled loop ran on its vectorised lane path (``None``: the numpy
        loop ran).
    """

    columns: Mapping[str, np.ndarray]
    rows: np.ndarray
    status: list[str]
    trip_reason: list[str | None]
    trip_detail: list[str | None] = field(default_factory=list)
    lane_rows: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Number of chips."""
        return int(self.rows.size)

    def log(self, i: int) -> dict[str, np.ndarray]:
        """Chip ``i``'s log: column -> array of its own length (as ``read_run_log`` gives)."""
        if isinstance(self.columns, BatchColumns):
            return self.columns.chip(i)
        k = int(self.rows[i])
        return {name: col[:k, i].copy() for name, col in self.columns.items()}


def compiled_law(controller: ControlLaw, n: int) -> ca.Function:
    """The law mapped over ``n`` chips and JIT-compiled to C as one loop, cached on the controller.

    The generated C evaluates the same expressions as the loop's generated
    C. Without a working C compiler the mapped ``casadi.Function`` is
    returned instead, with a ``RuntimeWarning`` (slower, same numbers).
    """
    key = ("batch_jit", n)
    cached = controller._cache.get(key)
    if cached is not None:
        return cached
    # imported here: the identify package is ~0.09 s of a Dask worker's start, and only this fallback uses it
    from ..identify.functions import JIT_OPTIONS

    f = controller.function
    ins = [ca.MX.sym(f.name_in(i), f.size1_in(i), n) for i in range(f.n_in())]
    directory = private_tempdir("thermo_casadi_batch_") + "/"  # per-user, removed at exit
    # the folder goes at exit (cache.private_tempdir): casadi's own clean-up would come after it
    opts = {
        **JIT_OPTIONS,
        "jit_cleanup": False,
        "jit_options": {
            **JIT_OPTIONS["jit_options"],
            "flags": ["-O2"],
            "directory": directory,
            "cleanup": False,
        },
    }
    try:
        mapped = ca.Function(f"{f.name()}_batch", ins, f.map(n)(*ins), f.name_in(), f.name_out(), opts)
    except RuntimeError as exc:
        warnings.warn(
            f"batch: no JIT compiler ({exc}); evaluating the casadi.Function instead",
            RuntimeWarning,
            stacklevel=2,
        )
        mapped = f.map(n)
    controller._cache[key] = mapped
    return mapped


def build_batch_plant(configs: Sequence[SimConfig]) -> BatchPlant:
    """The plants of ``configs`` stepped together (one kind, one structure)."""
    kinds = {c.kind for c in configs}
    if len(kinds) != 1:
        raise ConfigError(f"a batch needs chips of one kind, got {', '.join(sorted(kinds))}")
    dt = configs[0].dt_s
    if kinds == {"hammerstein"}:
        return HammersteinBatch([c.model for c in configs], dt)  # type: ignore[misc]
    return NetworkBatch([c.network for c in configs])  # type: ignore[misc]


class GaussStreams:
    """Per chip, the board's noise (:mod:`thermo_casadi.board.noise`), one draw per sample.

    Each noisy chip has its own generator and block, drawn with
    :func:`~thermo_casadi.board.noise.gauss_block` exactly as the single board
    draws it, so the batch's noise equals the board's bit for bit on any CPU.
    A chip with ``std == 0`` draws nothing (as the board), so its entries are exactly 0.

    Parameters
    ----------
    seeds, stds
        Seed and standard deviation (C) per chip.
    block
        Samples drawn per refill (even; the board's :data:`~thermo_casadi.board.noise.BLOCK`).
    """

    def __init__(self, seeds: Sequence[int], stds: Sequence[float], block: int = NOISE_BLOCK) -> None:
        self.seeds = [int(s) for s in seeds]
        self.std = np.asarray(stds, dtype=float)
        self.noisy = np.flatnonzero(self.std > 0)
        self.block = block + block % 2
        self._generators: list[np.random.RandomState] | None = None
        self._buffer = np.zeros((self.std.size, 0))
        self._k = 0

    @property
    def generators(self) -> list[np.random.RandomState]:
        """One generator per noisy chip, made on first use (the compiled loop seeds its own in C)."""
        if self._generators is None:
            self._generators = [mersenne_twister(self.seeds[i]) for i in self.noisy]
        return self._generators

    def draw(self) -> np.ndarray:
        """The next sample's noise per chip, shape ``(N,)``."""
        if self._k >= self._buffer.shape[1]:
            self._refill()
        out = self._buffer[:, self._k]
        self._k += 1
        return out

    def next_block(self, active: np.ndarray | None = None) -> np.ndarray:
        """The next :attr:`block` samples of every chip, shape ``(N, block)``.

        Chips not in ``active`` (those that stopped) get zeros and their
        generators stay where they are: nobody reads their noise again.
        """
        out = np.zeros((self.std.size, self.block))
        for i, rs in zip(self.noisy, self.generators, strict=True):
            if active is None or active[i]:
                # one chip at a time, 1-D: the same numpy calls on the same shapes as the board's
                out[i] = 0.0 + gauss_block(rs, self.block) * self.std[i]
        return out

    def _refill(self) -> None:
        self._buffer, self._k = self.next_block(), 0


#: The sensor fields one board shares between its chips (all but the film and the name).
_ELECTRONICS = tuple(
    f.name for f in fields(Calibration) if f.name not in ("r0_ohm", "a_per_c", "b_per_c2", "name")
)


class _Board:
    """The simulated board's firmware for many chips (no faults, no watchdog)."""

    def __init__(self, configs: Sequence[SimConfig]) -> None:
        self.configs = configs
        self.plant = build_batch_plant(configs)
        sensors = [c.sensor for c in configs]
        self.sensor = sensors[0]
        electronics = set(map(operator.attrgetter(*_ELECTRONICS), sensors))
        if len(electronics) != 1:
            raise ConfigError(
                "a batch needs one board: the chips' sensor electronics differ (only the film may)"
            )
        self.film = tuple(
            np.array([getattr(s, k) for s in sensors]) for k in ("r0_ohm", "a_per_c", "b_per_c2")
        )
        self.dt = configs[0].dt_s
        self.noise = GaussStreams([c.seed for c in configs], [c.noise_std_c for c in configs])
        self.v_max_v = np.array([c.v_max_v for c in configs], dtype=float)
        self.quad = np.array([c.supply_quadratic_per_v for c in configs], dtype=float)
        self.overtemp_code = self.sensor.celsius_to_codes(
            np.array([c.overtemp_c for c in configs], dtype=float), self.film
        )
        n = len(configs)
        self.dac = np.zeros(n, dtype=np.int64)
        self.fan = np.zeros(n, dtype=bool)
        self.latched = np.zeros(n, dtype=bool)

    def _check_temperature(self) -> None:
        hot = self.sensor.celsius_to_codes(self.plant.temperature_c, self.film) >= self.overtemp_code
        self.latched |= hot
        self.dac = np.where(self.latched, 0, self.dac)

    def exchange(self, dac: np.ndarray, running: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One exchange for every chip: ``(adc_code, applied dac_code, latched)`` before the plant steps."""
        self.dac = np.where(self.latched, 0, dac)
        self._check_temperature()
        latched = self.latched.copy()  # the status byte is made before the plant steps
        t = self.plant.temperature_c + self.noise.draw()
        adc = self.sensor.celsius_to_codes(t, self.film)
        applied = np.where(self.latched, 0, self.dac)
        v = applied * self.sensor.volts_per_code
        v = v + self.quad * v * v
        self.plant.step(np.minimum(np.maximum(v, 0.0), self.v_max_v), self.dt, self.fan)
        # (the firmware checks the cutoff again after the step; the next exchange's first check sees
        # the same temperature before anything acts on the latch, so it is done once, there)
        return adc, applied, latched


class _MappedLaw:
    """The law for every chip through CasADi's zero-copy buffers (state kept here, per chip)."""

    def __init__(self, controller: ControlLaw, n: int, params: np.ndarray) -> None:
        law = controller.function
        self.buffer, self.evaluate = compiled_law(controller, n).buffer()
        n_state, n_diag = law.size1_in(2), law.size1_out(2)
        # casadi matrices are column-major: an (m, n) block is numpy's (n, m) in C order
        self.r, self.y = np.zeros(n), np.zeros(n)
        self.state = np.zeros((n, n_state))
        self.params = np.ascontiguousarray(np.broadcast_to(params, (n, params.shape[-1])))
        self.v, self.new_state, self.diag = np.zeros(n), np.zeros((n, n_state)), np.zeros((n, n_diag))
        for i, a in enumerate((self.r, self.y, self.state, self.params)):
            self.buffer.set_arg(i, memoryview(a))
        for i, a in enumerate((self.v, self.new_state, self.diag)):
            self.buffer.set_res(i, memoryview(a))

    def step(self, setpoint: np.ndarray, measurement: np.ndarray, running: np.ndarray) -> tuple:
        """``(v, diagnostics)`` for every chip; the state moves on for the running ones."""
        self.r[:] = setpoint
        self.y[:] = measurement
        self.evaluate()
        self.state[running] = self.new_state[running]
        return self.v, self.diag


class _Interlocks:
    """The host interlocks of :class:`~thermo_casadi.runtime.safety.SafetyMonitor` that a batch can trip."""

    def __init__(self, limits: SafetyLimits, dt_s: float, n: int) -> None:
        self.limits = limits
        self.dt = dt_s
        self.over = np.zeros(n, dtype=np.int64)
        self.last = np.full(n, np.nan)

    def check(self, temperature: np.ndarray, latched: np.ndarray) -> tuple[np.ndarray, list[tuple[str, str]]]:
        """Chips that trip now, and ``(reason, detail)`` for each chip (empty strings if none)."""
        lim = self.limits
        n = temperature.size
        reasons = [("", "")] * n
        trip = np.zeros(n, dtype=bool)
        bad = ~np.isfinite(temperature)
        self.over = np.where(temperature > lim.max_temperature_c, self.over + 1, 0)
        hot = self.over >= lim.debounce_samples
        with np.errstate(invalid="ignore"):
            rate = (temperature - self.last) / self.dt
        fast = np.isfinite(rate) & (np.abs(rate) > lim.max_rate_c_per_s)
        for i in np.flatnonzero(latched | bad | hot | fast):
            trip[i] = True
            kind = (
                TRIP_BOARD if latched[i] else TRIP_NONFINITE if bad[i] else TRIP_OVER if hot[i] else TRIP_RATE
            )
            value = rate[i] if kind == TRIP_RATE else temperature[i]
            reasons[i] = trip_reason(kind, float(value), int(self.over[i]), lim)
        self.last = temperature.copy()
        return trip, reasons


#: Interlock kinds, in the order they are checked (the compiled loop returns these codes).
TRIP_BOARD, TRIP_NONFINITE, TRIP_OVER, TRIP_RATE = 1, 2, 3, 4


def trip_reason(kind: int, value: float, over: int, limits: SafetyLimits) -> tuple[str, str]:
    """``(reason, detail)`` of an interlock, as the numpy and the compiled loop report it.

    Parameters
    ----------
    kind
        ``TRIP_BOARD``, ``TRIP_NONFINITE``, ``TRIP_OVER`` or ``TRIP_RATE``.
    value
        The temperature in C, or the rate in C/s for ``TRIP_RATE``.
    over
        Samples over the limit so far (for ``TRIP_OVER``).
    limits
        The host interlock limits.

    Returns
    -------
    tuple of str
    """
    if kind == TRIP_BOARD:
        return "board_fault", "the board's own over-temperature cutoff has latched"
    if kind == TRIP_NONFINITE:
        return "sensor_fault", f"temperature reading is {value}"
    if kind == TRIP_OVER:
        return "over_temperature", f"{value:.2f} C > {limits.max_temperature_c:g} C for {over} samples"
    return "sensor_fault", f"temperature changes at {value:.0f} C/s"


def simulate_batch(
    controller: ControlLaw,
    configs: Sequence[SimConfig],
    program: Program,
    *,
    params: Any = None,
    final_hold_s: float = 10.0,
    fan_policy: str = "always_on",
    safety: SafetyLimits | None = None,
    max_samples: int | None = None,
    engine: str = "auto",
    columns: Sequence[str] | None = None,
) -> BatchResult:
    """Run ``program`` with ``controller`` on every chip of ``configs`` at once.

    Parameters
    ----------
    controller
        The law (its ``casadi.Function``) and its model; ``model_following``,
        ``linearizing`` or ``linear_v``.
    configs
        One simulated-board configuration per chip (one kind and structure,
        the controller's sample time; faults are not simulated).
    program
        The PCR program.
    params
        Parameter vector of the law (default ``controller.params``), or one row per chip
        (shape ``(N, P)``: ``--tune``'s gain grid runs as chips with their own gains).
    final_hold_s
        Length of a final ``hold_s: 0`` step.
    fan_policy
        ``always_on``, ``cooling`` or ``off``.
    safety
        Host interlock limits (default :class:`SafetyLimits`).
    max_samples
        Stop after this many samples (default: the program's estimate, x4, + 20 s).
    engine
        ``compiled`` (the loop in C, :mod:`.compiled`), ``numpy``
        (the loop below), or ``auto``: compiled where it can be, else numpy with a
        one-line ``RuntimeWarning`` saying why (no C compiler).
    columns
        The log columns to keep (default: all of :data:`BATCH_COLUMNS`;
        :data:`FIGURE_COLUMNS` is what a chip's figures need, and the loop writes less).

    Returns
    -------
    BatchResult

    Raises
    ------
    ConfigError
        Mixed plants, a sample time other than the controller's, faults in a
        plant, or an unknown fan policy or engine.
    """
    if engine not in ENGINES:
        raise ConfigError(f"engine = {engine!r}: expected one of {', '.join(ENGINES)}")
    if fan_policy not in FAN_POLICIES:
        raise ConfigError(f"fan_policy = {fan_policy!r}: expected one of {', '.join(FAN_POLICIES)}")
    if not configs:
        raise ConfigError("a batch needs at least one chip")
    dt = controller.dt_s
    for c in configs:
        if abs(c.dt_s - dt) > 1e-12:
            raise ConfigError(f"plant {c.name}: dt_s = {c.dt_s}: expected the controller's {dt} s")
        if c.faults != type(c.faults)():
            raise ConfigError(f"plant {c.name}: faults are not simulated in a batch; remove 'faults:'")
    n = len(configs)
    safety = safety or SafetyLimits()
    names = BATCH_COLUMNS if columns is None else tuple(columns)
    unknown = [c for c in names if c not in BATCH_COLUMNS]
    if unknown:
        raise ConfigError(
            f"columns: {unknown[0]!r} is not a batch column; expected some of {', '.join(BATCH_COLUMNS)}"
        )
    p = np.asarray(controller.params if params is None else params, dtype=float)
    if p.ndim == 2 and p.shape[0] != n:
        raise ConfigError(f"params: {p.shape[0]} rows for {n} chips; expected one vector or one row per chip")
    q_domain = controller.options.kind in ("linearizing", "model_following")
    host = [c.sensor for c in configs]  # the host knows each chip's calibration (as run --plant does)
    cal = host[0]
    film = tuple(np.array([getattr(s, k) for s in host]) for k in ("r0_ohm", "a_per_c", "b_per_c2"))
    board = _Board(configs)
    seq = BatchSequencer(program, n, final_hold_s=final_hold_s)
    estimate = program.estimate_duration_s(start_c=25.0)
    limit = max_samples or math.ceil((estimate * 4 + 20.0) / dt)
    if engine != "numpy":
        expected = min(limit, math.ceil(estimate * 1.25 / dt) + NOISE_BLOCK)  # log rows to allocate first
        compiled = _run_compiled(
            controller, board, seq, p, fan_policy, safety, (limit, expected), engine, names
        )
        if compiled is not None:
            return compiled
    interlocks = _Interlocks(safety, dt, n)
    law = _MappedLaw(controller, n, p)
    running = np.ones(n, dtype=bool)
    rows = np.zeros(n, dtype=np.int64)
    status = ["completed"] * n
    reasons: list[str | None] = [None] * n
    details: list[str | None] = [None] * n
    fan: np.ndarray | None = None
    v = np.zeros(n)
    logged: dict[str, list[np.ndarray]] = {name: [] for name in BATCH_COLUMNS}
    adc, applied, latched = board.exchange(np.zeros(n, dtype=np.int64), running)
    for k in range(limit):
        t_s = k * dt
        if k > 0:
            adc, applied, latched = board.exchange(cal.volts_to_dacs(v), running)
        temperature = cal.codes_to_celsius(adc, film)
        trip, why = interlocks.check(temperature, latched)
        if trip.any():
            for i in np.flatnonzero(trip & running):
                status[i], (reasons[i], details[i]) = "tripped", why[i]
            running &= ~trip
        cmd = seq.update(t_s, temperature, running)
        running &= cmd.active
        if not running.any():
            break
        if k == 0:
            init = controller.init_function.map(n)
            law.state[:] = np.array(init(cmd.setpoint_c[None, :], temperature[None, :], p.T)).T
        out_v, diag = law.step(cmd.setpoint_c, temperature, running)
        v = np.where(running, out_v, 0.0)
        want = fan_wanted(fan_policy, cmd.setpoint_c, temperature)
        fan = want.copy() if fan is None else np.where(running, want, fan)
        board.fan = fan
        q = diag[:, 2] if q_domain else np.asarray(controller.model.q_of_v(v), dtype=float)
        row = (
            np.full(n, t_s),
            cmd.setpoint_c,
            cmd.target_c,
            temperature,
            applied * cal.volts_per_code,
            v,
            q,
            diag[:, 5],
            diag[:, 4],
            adc,
            applied,
            fan,
            cmd.step,
        )
        for name, value in zip(BATCH_COLUMNS, row, strict=True):
            logged[name].append(np.array(value, dtype=float))
        rows += running
    stacked = {name: np.array(col) if col else np.zeros((0, n)) for name, col in logged.items()}
    past_end = np.arange(len(logged["t_s"]))[:, None] >= rows[None, :]
    for col in stacked.values():
        col[past_end] = np.nan
    derive = _derive_info(controller, seq, cal.volts_per_code, fan_policy)
    return BatchResult(BatchColumns(stacked, rows, names, derive), rows, status, reasons, details)


def _derive_info(controller: ControlLaw, seq: BatchSequencer, volts_per_code: float, fan_policy: str) -> dict:
    """What :class:`BatchColumns` needs to make its derived columns."""
    return {
        "dt": controller.dt_s,
        "targets": seq.target,
        "volts_per_code": volts_per_code,
        "fan_policy": fan_policy,
    }


#: Engines of :func:`simulate_batch`.
ENGINES = ("auto", "compiled", "numpy")


def _run_compiled(
    controller: ControlLaw,
    board: _Board,
    seq: BatchSequencer,
    params: np.ndarray,
    fan_policy: str,
    safety: SafetyLimits,
    limits: tuple[int, int],
    engine: str,
    names: Sequence[str],
) -> BatchResult | None:
    """The batch through the compiled loop, or ``None`` (``auto``) when it cannot run here."""
    from .compiled import BatchBuildError, run_compiled  # compiled imports this module's helpers

    try:
        kept, rows, codes, values, over, laned = run_compiled(
            controller, board, seq, params, fan_policy, safety, limits[0], kept_columns(names), limits[1]
        )
    except BatchBuildError as exc:
        if engine == "compiled":
            raise
        warnings.warn(
            f"batch: {exc}; running the numpy loop instead (slower, same numbers)",
            RuntimeWarning,
            stacklevel=3,
        )
        return None
    columns = BatchColumns(
        kept, rows, names, _derive_info(controller, seq, board.sensor.volts_per_code, fan_policy)
    )
    status = ["tripped" if c else "completed" for c in codes]
    reasons: list[str | None] = [None] * rows.size
    details: list[str | None] = [None] * rows.size
    for i in np.flatnonzero(codes):
        reasons[i], details[i] = trip_reason(int(codes[i]), float(values[i]), int(over[i]), safety)
    return BatchResult(columns, rows, status, reasons, details, laned)
