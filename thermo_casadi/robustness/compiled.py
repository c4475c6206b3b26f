"""The batch closed loop as one compiled C library: every chip, every sample, no numpy per sample.

:func:`simulate_compiled` runs what :func:`~thermo_casadi.robustness.batch.simulate_batch`'s
numpy loop runs (the exchange, the plant, the host's calibration and
interlocks, the sequencer, the law, the fan policy) in a C loop over chips
and samples: ``c/batch_loop.c`` (hand-written, one C statement per numpy
operation of ``batch.py``, in the same order) after the CasADi-generated C
of the controller's law and its initial state. Numpy stays at the edges:
the parameters going in and the logs coming out. The noise is the board's
(:mod:`thermo_casadi.board.noise`), drawn in C a block of 256 samples per chip
between calls of the loop: the chips' Mersenne Twisters seeded as Python seeds
them and ``gauss_blocks``' transform in the same IEEE operations
(``c/gauss.c``), so it equals the board's to the bit on any CPU.

Chips run side by side, :data:`LANES` at a time, on a vectorised **lane
path** (AVX2 where the CPU has it, chosen when the library is loaded): the
exchange, the plant step and the calibration as loops over the lanes, the
law as its CasADi instructions written per lane (:mod:`.lanes`), the
interlocks and the sequencer chip by chip. A sample where a running chip
leaves the common path (below 0 C, the board's latch, an ADC code at a rail)
runs chip by chip instead, and so do thermal-network chips and laws with no
lane form; both paths do the same IEEE operations, so they agree to the bit
(``tests/test_robustness_compiled.py``).

The library is built once per controller structure (the law's generated C;
its gains and the program, the plant parameters and the chip count are
run-time data, so ``--tune`` reuses it) and kept in the per-user cache
(:mod:`thermo_casadi.cache`: mode 0700, owner checked, SHA-256 recorded at
build and checked on a private copy before it is loaded). Both plant kinds:
the Hammerstein chips' exact ZOH and the thermal network's RK4.
"""

from __future__ import annotations

import ctypes
import hashlib
import itertools
import math
import shutil
import subprocess
import sys
import threading
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..board.noise import seed_words
from ..cache import cache_dir, cached, load_verified, private_tempdir, store
from ..control.law import ControlLaw
from ..errors import ThermoCasadiError
from ..plant.network import MAX_SUBSTEP_S
from ..plant.platinum import IEC_C
from ..runtime.safety import SafetyLimits
from .columns import BATCH_COLUMNS
from .lanes import lane_law_source
from .plants import HammersteinBatch, NetworkBatch

if TYPE_CHECKING:
    from .batch import _Board
    from .sequencer import BatchSequencer

#: gcc flags: ``-O3`` (the whole vectoriser and loop optimiser: none of its options changes a value);
#: no FMA contraction, so each C statement rounds as the numpy operation it mirrors;
#: no semantic interposition, so the law's generated C is inlined into the loop (values unchanged).
#: ``-fopenmp-simd -fno-math-errno -fno-trapping-math``: the lane path's ``#pragma omp simd`` loops vectorise
#: (``sqrt`` inline, selects if-converted); they change errno and the FP exception flags, not values.
#: No OpenMP runtime is linked.
CFLAGS = (
    "-shared",
    "-fPIC",
    "-O3",
    "-ffp-contract=off",
    "-fno-fast-math",
    "-fno-semantic-interposition",
    "-fopenmp-simd",
    "-fno-math-errno",
    "-fno-trapping-math",
)
#: Chips stepped side by side in the C loop: the lanes of its vectorised path.
LANES = 16
#: Whether the loop may step chips on its lane path (off: chip by chip only; the tests compare the two).
LANE_PATH = True
#: Samples per C call (the noise block of :mod:`thermo_casadi.board.noise`).
SEGMENT = 256
#: Layout of the C side's per-chip state (``batch_loop.c``: ``D_*`` doubles, ``I_*`` ints).
_D_N, _I_N = 5, 10
_D_LAST_T, _D_SETPOINT, _D_HOLD_START = 1, 2, 3
_I_RUNNING, _I_OVER, _I_ROWS, _I_TRIP, _I_LANED = 0, 2, 6, 7, 9
#: Words of one chip's Mersenne Twister state in the C loop (``c/mt19937.c``: 624 and the index).
_MT_WORDS = 625
#: Fan policy -> the C loop's code (``batch_loop.c``, step 5).
_FAN_CODES = {"always_on": 0, "off": 1, "cooling": 2}

#: Put before the law's C: its ``exp`` calls take only parameters (``exp(-dt / tau)``), the same every
#: sample, so the last argument's value is kept (per thread); the same ``exp``, called less often.
_EXP_MEMO = """static _Thread_local double tcb_exp_x = NAN, tcb_exp_y = NAN;
static inline double tcb_exp(double x) {
  if (x != tcb_exp_x) { tcb_exp_y = exp(x); tcb_exp_x = x; }
  return tcb_exp_y;
}
#define exp tcb_exp
"""

_LOADED: dict[str, ctypes.CDLL] = {}
#: The last few loop sources, by what they are made of (the law's functions, :data:`LANES`): a study's
#: chunks and ``--tune``'s grid call the loop with one controller again and again, and writing its
#: source (CasADi's code generator and the lane form) costs ~3 ms.
_SOURCES: dict[tuple[int, int, int], tuple[ca.Function, ca.Function, str]] = {}
_SOURCES_KEPT = 8


class BatchBuildError(ThermoCasadiError):
    """The compiled batch loop cannot be built (no C compiler, or it fails)."""


def loop_source(controller: ControlLaw) -> str:
    """The C source of the library: the law's and its initial state's generated C, then the driver loop."""
    law, init = controller.function, controller.init_function
    gen = ca.CodeGenerator("tcb_law.c", {"with_header": False})
    gen.add(law)
    gen.add(init)
    macros = {
        "LAW": law.name(),
        "INIT": init.name(),
        "LAW_SZ_ARG": law.sz_arg(),
        "LAW_SZ_RES": law.sz_res(),
        "LAW_SZ_IW": law.sz_iw(),
        "LAW_SZ_W": law.sz_w(),
        "INIT_SZ_ARG": init.sz_arg(),
        "INIT_SZ_RES": init.sz_res(),
        "INIT_SZ_IW": init.sz_iw(),
        "INIT_SZ_W": init.sz_w(),
        "LAW_NS": law.size1_in(2),
        "LAW_ND": law.size1_out(2),
        "IEC_C": f"({IEC_C!r})",
    }
    c_dir = resources.files(__package__).joinpath("c")
    driver = c_dir.joinpath("batch_loop.c").read_text(encoding="utf-8")
    twister = c_dir.joinpath("mt19937.c").read_text(encoding="utf-8")
    normals = c_dir.joinpath("gauss.c").read_text(encoding="utf-8")
    lanes = lane_law_source(law)
    macros["TCB_GROUP"] = LANES
    if lanes is not None:
        macros["TCB_LANES"] = 1
    defines = "".join(f"#define {k} {v}\n" for k, v in macros.items())
    law_c = gen.dump().replace("#include <math.h>\n", "#include <math.h>\n" + _EXP_MEMO, 1)
    return law_c + "\n" + defines + (lanes or "") + driver + "\n" + twister + "\n" + normals


def batch_library(controller: ControlLaw) -> Path:
    """The compiled loop for ``controller``, from the per-user cache or built into it.

    Raises
    ------
    BatchBuildError
        No C compiler on PATH, or it fails on the source.
    """
    law, init = controller.function, controller.init_function
    key = (id(law), id(init), LANES)
    known = _SOURCES.get(key)
    if known is not None and known[0] is law and known[1] is init:  # the same objects, not new ones at the id
        source = known[2]
    else:
        source = loop_source(controller)
        if len(_SOURCES) >= _SOURCES_KEPT:
            _SOURCES.pop(next(iter(_SOURCES)))
        _SOURCES[key] = (law, init, source)
    digest = hashlib.sha256((source + "\0" + " ".join(CFLAGS)).encode()).hexdigest()
    target = cache_dir("batch") / f"{digest[:20]}-libbatch.so"
    if cached(target):
        return target
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        raise BatchBuildError("no C compiler (gcc or cc) on PATH for the compiled batch loop")
    work = Path(private_tempdir("thermo_casadi_batchlib_"))
    (work / "batch.c").write_text(source, encoding="utf-8")
    proc = subprocess.run(
        [gcc, *CFLAGS, "-o", str(work / "libbatch.so"), str(work / "batch.c"), "-lm"],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        raise BatchBuildError(f"{gcc} failed on the batch loop: {proc.stderr.strip()[-400:]}")
    store(work / "libbatch.so", target)  # atomic, with its SHA-256 beside it
    shutil.rmtree(work, ignore_errors=True)
    return target


def load_library(path: Path) -> ctypes.CDLL:
    """``path`` loaded once per process, from a private copy whose SHA-256 is the one recorded at build."""
    key = str(path)
    lib = _LOADED.get(key)
    if lib is not None:
        return lib
    lib = load_verified(path, "tc-batch-")  # what is loaded is what was built
    doubles = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
    ints = np.ctypeslib.ndpointer(dtype=np.intc, flags="C_CONTIGUOUS")
    words = np.ctypeslib.ndpointer(dtype=np.uint32, flags="C_CONTIGUOUS")
    longs = np.ctypeslib.ndpointer(dtype=np.int64, flags="C_CONTIGUOUS")
    c_int = ctypes.c_int
    lib.tcb_run.argtypes = (
        [c_int] * 5
        + [doubles] * 4
        + [c_int, doubles, doubles, doubles, doubles, ints]
        + [words, longs, doubles, doubles]  # the noise: generators, each chip's row of them, std, scratch
        + [ctypes.POINTER(ctypes.c_void_p), c_int, doubles]
    )
    lib.tcb_run.restype = c_int
    lib.tcb_mt_seed.argtypes = [c_int, words, longs, words]
    lib.tcb_mt_seed.restype = c_int
    lib.tcb_mt_uniforms.argtypes = [c_int, longs, words, c_int, doubles]
    lib.tcb_mt_uniforms.restype = None
    lib.tcb_noise.argtypes = [c_int, longs, longs, words, c_int, doubles, doubles]
    lib.tcb_noise.restype = c_int
    lib.tcb_gauss.argtypes = [c_int, doubles, doubles]
    lib.tcb_gauss.restype = None
    _LOADED[key] = lib
    return lib


def _flag(value: object) -> float:
    return 1.0 if value else 0.0


def mt_states(lib: ctypes.CDLL, seeds: Sequence[int]) -> np.ndarray:
    """Every seed's ``random.Random(seed)`` state, seeded in C at once: ``(N, 625)`` words, the index last.

    Parameters
    ----------
    lib
        The loaded batch library.
    seeds
        One seed per generator (any Python int; negative ones as ``random.seed`` takes them).

    Returns
    -------
    numpy.ndarray
        ``uint32`` rows: ``random.Random(seed).getstate()[1]`` per seed.
    """
    magnitudes = [abs(int(s)) for s in seeds]  # random.seed's key is |seed|
    if max(magnitudes, default=0) < 2**32:  # one word each: seed_words' common case, without lists
        flat = np.array(magnitudes, dtype=np.uint32)
        starts = np.arange(len(magnitudes) + 1, dtype=np.int64)
    else:
        keys = [seed_words(s) for s in magnitudes]
        starts = np.zeros(len(keys) + 1, dtype=np.int64)
        np.cumsum([len(k) for k in keys], out=starts[1:])
        flat = np.fromiter(itertools.chain.from_iterable(keys), dtype=np.uint32, count=int(starts[-1]))
    states = np.empty((len(magnitudes), _MT_WORDS), dtype=np.uint32)
    if lib.tcb_mt_seed(len(magnitudes), flat, starts, states):
        raise MemoryError("the compiled batch loop could not hold a seed's words")
    return states


def mt_uniforms(lib: ctypes.CDLL, states: np.ndarray, which: np.ndarray, count: int) -> np.ndarray:
    """The next ``count`` ``random()`` of the generators ``which`` (rows of ``states``, moved on in place).

    Parameters
    ----------
    lib
        The loaded batch library.
    states
        Generator states from :func:`mt_states`.
    which
        Rows of ``states`` to draw from.
    count
        Draws per generator.

    Returns
    -------
    numpy.ndarray
        ``(len(which), count)`` uniforms in ``[0, 1)``.
    """
    which = np.ascontiguousarray(which, dtype=np.int64)
    out = np.empty((which.size, count))
    lib.tcb_mt_uniforms(which.size, which, states, count, out)
    return out


class _Noise:
    """The chips' noise generators for the C loop, which draws each running chip's block itself.

    Each noisy chip's Mersenne Twister is seeded as ``random.Random(seed)``
    (:func:`mt_states`); ``gen[i]`` is chip ``i``'s row of ``states`` (-1: no
    noise). ``tcb_run`` draws :data:`SEGMENT` samples of every running chip
    per call, :data:`LANES` chips at a time into
    ``scratch``: ``0.0 + z * std`` with ``z`` from ``gauss_blocks``'
    arithmetic (``c/gauss.c``), the board's samples to the bit.
    """

    def __init__(self, lib: ctypes.CDLL, seeds: Sequence[int], std: np.ndarray) -> None:
        self.std = np.ascontiguousarray(std, dtype=float)
        noisy = np.flatnonzero(self.std > 0)
        self.states = mt_states(lib, [seeds[i] for i in noisy])
        if not noisy.size:
            self.states = np.zeros((1, _MT_WORDS), dtype=np.uint32)  # a valid pointer; no chip reads it
        self.gen = np.full(self.std.size, -1, dtype=np.int64)
        self.gen[noisy] = np.arange(noisy.size)
        self.scratch = np.zeros((LANES, SEGMENT))


def run_compiled(
    controller: ControlLaw,
    board: _Board,
    sequencer: BatchSequencer,
    params: np.ndarray,
    fan_policy: str,
    safety: SafetyLimits,
    limit: int,
    kept: Sequence[str] = BATCH_COLUMNS,
    expected: int | None = None,
) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run the compiled loop over a batch's board and sequencer (built by ``batch.py``).

    Parameters
    ----------
    controller
        The law.
    board
        The batch's ``_Board`` (Hammerstein plant, films, supply, latch threshold, noise streams).
    sequencer
        The batch's :class:`~thermo_casadi.robustness.sequencer.BatchSequencer` (its step table).
    params
        The law's parameter vector, or one row per chip.
    fan_policy
        One of :data:`~thermo_casadi.runtime.loop.FAN_POLICIES`.
    safety
        The host interlock limits.
    limit
        Most samples to run.
    kept
        The log columns to write (of :data:`~thermo_casadi.robustness.batch.BATCH_COLUMNS`).
    expected
        Log rows to allocate at first (they grow if the run is longer; default ``limit``).

    Returns
    -------
    tuple
        ``(columns {name: (K', N)}, rows (N,), trip code (N,), trip value (N,), over count (N,), lane
        rows (N,))``; each column is valid up to each chip's row count (``K' >= max rows``); lane rows:
        the samples each chip ran on the vectorised lane path.

    Raises
    ------
    BatchBuildError
        The library cannot be built.
    """
    lib = load_library(batch_library(controller))
    cal = board.sensor
    plant_rows, x, ambient, plant_flags = _plant_rows(board.plant)
    n, nx = x.shape
    r0, a, b = board.film
    tail = np.stack([ambient, r0, a, b, board.v_max_v, board.quad, board.overtemp_code.astype(float)], axis=1)
    chipp = np.ascontiguousarray(np.hstack([plant_rows, tail]))
    law_model = controller.model
    _, _, lq = law_model.structure.split(law_model.theta)
    seq = sequencer
    steps = np.ascontiguousarray(
        np.stack([seq.target, seq.ramp, seq.hold, seq.pause.astype(float)], axis=1).ravel()
    )
    cfg = np.array(
        [
            controller.dt_s,
            cal.amp_gain,
            cal.sense_current_a,
            cal.amp_offset_v,
            cal.adc_vref_v,
            float(cal.adc_max),
            cal.volts_per_code,
            float(cal.dac_limit),
            safety.max_temperature_c,
            float(safety.debounce_samples),
            safety.max_rate_c_per_s,
            seq.band,
            float(_FAN_CODES[fan_policy]),
            _flag(controller.options.kind in ("linearizing", "model_following")),
            _flag(law_model.structure.input == "v2"),
            plant_flags["v2"],
            float(seq.n_steps),
            float(nx),
            plant_flags["npq"],
            float(len(lq)),
            float(limit),
            plant_flags["kind"],
            board.dt,
            float(max(1, math.ceil(board.dt / MAX_SUBSTEP_S - 1e-9))),  # network_rk4's sub-steps
            float(chipp.shape[1]),
            _flag(LANE_PATH),
        ]
    )
    zs = np.zeros((n, controller.function.size1_in(2)))
    dstate = np.zeros((n, _D_N))
    dstate[:, [_D_LAST_T, _D_SETPOINT, _D_HOLD_START]] = np.nan
    istate = np.zeros((n, _I_N), dtype=np.intc)
    istate[:, _I_RUNNING] = 1
    trip_val = np.zeros((n, 2))
    law_p = np.ascontiguousarray(params, dtype=float)
    p_stride = law_p.shape[1] if law_p.ndim == 2 else 0
    lq_arr = np.array([float(c) for c in lq], dtype=float)
    noise = _Noise(lib, board.noise.seeds, board.noise.std)
    columns = _Columns(kept, n, min(limit, expected or limit))
    for k0 in range(0, limit, SEGMENT):
        nk = min(SEGMENT, limit - k0)
        alive = lib.tcb_run(
            n, k0, nk, SEGMENT, cfg.size, cfg, chipp, steps, law_p, p_stride, lq_arr, x, zs, dstate, istate,
            noise.states, noise.gen, noise.std, noise.scratch, columns.pointers(k0 + nk), columns.capacity,
            trip_val,
        )  # fmt: skip
        if alive < 0:
            why = {
                -1: "the law's generated C returned an error",
                -2: "its cfg[] layout or noise block differs",
                -3: "no memory for the lanes' log rows",
            }.get(alive, f"it returned {alive}")
            raise BatchBuildError(f"the compiled batch loop: {why}")
        if alive == 0:
            break
    rows = istate[:, _I_ROWS].astype(np.int64)
    kept = {name: col.T for name, col in columns.kept.items()}  # (samples, chips) views
    return (
        kept,
        rows,
        istate[:, _I_TRIP].copy(),
        trip_val[:, 0].copy(),
        trip_val[:, 1].astype(int),
        istate[:, _I_LANED].astype(np.int64),
    )


class _BlockPool:
    """Memory for the loop's log columns, handed out again once no array made from it is alive.

    A batch's columns are fresh memory that the kernel faults in and zeroes at
    the first write (24 bytes a chip-sample for a study's columns: ~7 ns of
    ~60 on the 2-core AMD VM), and a study's chunks on a worker ask for the same
    sizes again and again. A block goes out again only when nothing but the
    pool refers to it: every array made from it (a column, its transpose, a
    chip's slice) holds it as its ``base``, so CPython's reference count says
    whether a result still reads it, and a live result's numbers are never
    written over.

    Parameters
    ----------
    max_bytes
        The most the pool holds: beyond it, the oldest free blocks are let go.
    max_block
        Bigger arrays are not pooled (a one-off batch's memory goes back when its result does).
    """

    def __init__(self, max_bytes: int, max_block: int) -> None:
        self.max_bytes, self.max_block = max_bytes, max_block
        self._blocks: list[np.ndarray] = []
        self._lock = threading.Lock()

    def _free(self, i: int) -> bool:
        """Whether block ``i`` is referred to by the pool alone: its list, ``block`` and the argument, 3."""
        block = self._blocks[i]
        return sys.getrefcount(block) == 3

    def empty(self, shape: tuple[int, ...]) -> np.ndarray:
        """An uninitialised float array of ``shape`` (a view of one of the pool's blocks)."""
        count = math.prod(shape)
        if 8 * count > self.max_block:
            return np.empty(shape)
        with self._lock:
            order = sorted(range(len(self._blocks)), key=lambda i: self._blocks[i].size)
            for i in order:  # the smallest free block that holds it
                if self._blocks[i].size >= count and self._free(i):
                    return self._blocks[i][:count].reshape(shape)
            self._blocks.append(np.empty(max(count, 1)))
            total = sum(b.nbytes for b in self._blocks)
            i = 0
            while total > self.max_bytes and i < len(self._blocks) - 1:  # oldest free ones first
                if self._free(i):
                    total -= self._blocks.pop(i).nbytes
                else:
                    i += 1
            return self._blocks[-1][:count].reshape(shape)


#: The loop's column memory in this process (a worker's chunks reuse it): 128 MiB at most, in blocks of at
#: most 32 MiB (a study's chunk of ~600 chips x Fig. 10 needs 7 MB a column).
_POOL = _BlockPool(128 * 2**20, 32 * 2**20)


class _Columns:
    """The columns the C loop writes, chip-major ``(chips, samples)``, grown (doubling) as runs get longer.

    Chip-major: a chip's samples are adjacent, so each chip of the loop writes
    along its own rows (one page, not one page per sample). The memory comes
    from :data:`_POOL`.
    """

    def __init__(self, names: Sequence[str], n: int, capacity: int) -> None:
        self.n, self.capacity = n, capacity
        self.kept = {name: _POOL.empty((n, capacity)) for name in names}
        self._ptrs = (ctypes.c_void_p * len(BATCH_COLUMNS))()

    def pointers(self, samples: int) -> ctypes.Array:
        """The C loop's ``cols[]`` for a call writing samples up to ``samples`` (those before are kept)."""
        if samples > self.capacity:
            grown = max(samples, 2 * self.capacity)
            for name, col in self.kept.items():
                new = _POOL.empty((self.n, grown))
                new[:, : self.capacity] = col
                self.kept[name] = new
            self.capacity = grown
        for j, name in enumerate(BATCH_COLUMNS):
            col = self.kept.get(name)
            self._ptrs[j] = None if col is None else col.ctypes.data
        return self._ptrs


def _plant_rows(plant: HammersteinBatch | NetworkBatch) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Per chip the plant's row of the C loop, its state, its ambient, and the plant's flags for ``cfg``.

    Hammerstein: ``Ad`` (row-major), ``Bd``, the ``q`` polynomial's coefficients; network:
    ``C1, C2, G12, G1a, G2a, R0, A, B, fan_factor`` (``batch_loop.c``'s ``N_*``).
    """
    if isinstance(plant, NetworkBatch):
        p = plant.params
        fields = ("C1_j_per_k", "C2_j_per_k", "G12_w_per_k", "G1a_w_per_k", "G2a_w_per_k", "R0_ohm", "A", "B")
        n = plant.t1.size
        rows = np.stack(
            [np.broadcast_to(np.asarray(getattr(p, f), dtype=float), (n,)) for f in fields]
            + [np.broadcast_to(np.asarray(p.fan_factor, dtype=float), (n,))],
            axis=1,
        )
        x = np.ascontiguousarray(np.stack([plant.t1, plant.t2], axis=1), dtype=float)
        return rows, x, np.asarray(p.ambient_c, dtype=float), {"kind": 1.0, "v2": 0.0, "npq": 0.0}
    n, nx = plant.x.shape
    _, _, pq = plant.structure.split(plant.theta)
    columns = [np.broadcast_to(np.asarray(c, dtype=float), (n,)) for c in pq]
    pq_rows = np.stack(columns, axis=1) if columns else np.zeros((n, 0))
    rows = np.hstack([plant.Ad.reshape(n, nx * nx), plant.Bd, pq_rows])
    flags = {"kind": 0.0, "v2": _flag(plant.structure.input == "v2"), "npq": float(len(pq))}
    return rows, np.ascontiguousarray(plant.x, dtype=float), plant.ambient_c, flags
