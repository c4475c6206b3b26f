"""Generated C for the whole MPC step (CasADi codegen of the QP and ``qrqp``), called through ctypes.

Generate, build and load are separate steps. The build happens in a
folder of its own (no ``chdir``); the loader declares every symbol's
``argtypes``/``restype``, checks ``casadi_int`` is ``long long int``
(casadi issue #2616), sizes the work arrays from ``<name>_work`` at run time
(issues #2492, #3697), calls ``incref``/``checkout``/``release`` and checks
every status code. Buffers are allocated once; a call copies inputs in and
outputs out of preallocated ``ctypes`` arrays.
"""

from __future__ import annotations

import contextlib
import ctypes
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import CodegenError

CASADI_INT = ctypes.c_longlong


def generate(function: ca.Function, out_dir: str | Path) -> Path:
    """Write ``<name>.c`` and ``<name>.h`` for ``function`` into ``out_dir``; return the C file."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = function.name()
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_int": "long long int"})
    cg.add(function)
    cg.generate(str(out) + "/")
    return out / f"{name}.c"


def build(c_file: str | Path, compiler: str | None = None) -> Path:
    """Compile ``c_file`` into a shared library next to it; return the library path.

    Raises
    ------
    CodegenError
        No C compiler found, or compilation failed (with the compiler's message).
    """
    c_file = Path(c_file)
    cc = compiler or shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise CodegenError("no C compiler (gcc or cc) on PATH: install one or run the MPC with codegen off")
    lib = c_file.with_suffix(".so")
    cmd = [cc, "-O2", "-fPIC", "-shared", str(c_file), "-o", str(lib), *solver_flags(c_file), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise CodegenError(f"compiling {c_file} failed ({' '.join(cmd)}):\n{proc.stderr[-2000:]}")
    return lib


def solver_flags(c_file: Path) -> list[str]:
    """Compiler flags for solvers the generated code links against.

    ``qrqp`` is generated inline (no flags). ``daqp`` code includes
    ``<daqp/api.h>`` and calls the DAQP library; the CasADi wheel ships both
    (``casadi/include/daqp``, ``casadi/libdaqp.so``), so we compile against them.
    """
    root = Path(ca.__file__).resolve().parent
    text = c_file.read_text(encoding="utf-8", errors="replace")
    if "#include <daqp/" not in text:
        return []
    if not (root / "include" / "daqp").is_dir() or not list(root.glob("libdaqp*")):
        raise CodegenError(f"generated code needs DAQP, but {root} has no include/daqp or libdaqp")
    return [f"-I{root / 'include'}", f"-L{root}", "-ldaqp", f"-Wl,-rpath,{root}"]


class CompiledFunction:
    """A generated CasADi function in a shared library, called with numpy vectors.

    Parameters
    ----------
    lib_path
        The shared library from :func:`build`.
    function
        The CasADi function it was generated from (names and dense sizes of
        inputs and outputs).
    """

    def __init__(self, lib_path: str | Path, function: ca.Function) -> None:
        self.path = Path(lib_path)
        self.name = function.name()
        try:
            self.lib = ctypes.CDLL(str(self.path))
        except OSError as exc:
            raise CodegenError(f"cannot load {self.path}: {exc}") from exc
        f = self.name
        self._eval = self._symbol(f, ctypes.c_int, [
            ctypes.POINTER(ctypes.POINTER(ctypes.c_double)),
            ctypes.POINTER(ctypes.POINTER(ctypes.c_double)),
            ctypes.POINTER(CASADI_INT),
            ctypes.POINTER(ctypes.c_double),
            ctypes.c_int,
        ])  # fmt: skip
        work = self._symbol(f"{f}_work", ctypes.c_int, [ctypes.POINTER(CASADI_INT)] * 4)
        self._incref = self._symbol(f"{f}_incref", None, [])
        self._decref = self._symbol(f"{f}_decref", None, [])
        self._checkout = self._symbol(f"{f}_checkout", ctypes.c_int, [])
        self._release = self._symbol(f"{f}_release", None, [ctypes.c_int])
        n_in = self._symbol(f"{f}_n_in", CASADI_INT, [])()
        n_out = self._symbol(f"{f}_n_out", CASADI_INT, [])()
        if n_in != function.n_in() or n_out != function.n_out():
            raise CodegenError(
                f"{self.path}: {n_in} inputs / {n_out} outputs, expected {function.n_in()} / "
                f"{function.n_out()} -- rebuild the library"
            )
        sz = [CASADI_INT() for _ in range(4)]
        if work(*[ctypes.byref(s) for s in sz]) != 0:
            raise CodegenError(f"{f}_work failed")
        sz_arg, sz_res, sz_iw, sz_w = (max(1, s.value) for s in sz)
        self._in_sizes = [function.nnz_in(i) for i in range(function.n_in())]
        self._out_sizes = [function.nnz_out(i) for i in range(function.n_out())]
        for i in range(function.n_in()):
            if not function.sparsity_in(i).is_dense():
                raise CodegenError(f"input {function.name_in(i)} is sparse: only dense I/O is supported")
        self._ins = [(ctypes.c_double * max(1, n))() for n in self._in_sizes]
        self._outs = [(ctypes.c_double * max(1, n))() for n in self._out_sizes]
        self._arg = (ctypes.POINTER(ctypes.c_double) * sz_arg)()
        self._res = (ctypes.POINTER(ctypes.c_double) * sz_res)()
        for i, buf in enumerate(self._ins):
            self._arg[i] = ctypes.cast(buf, ctypes.POINTER(ctypes.c_double))
        for i, buf in enumerate(self._outs):
            self._res[i] = ctypes.cast(buf, ctypes.POINTER(ctypes.c_double))
        self._iw = (CASADI_INT * sz_iw)()
        self._w = (ctypes.c_double * sz_w)()
        self._in_views = [
            np.frombuffer(b, dtype=np.float64, count=n)
            for b, n in zip(self._ins, self._in_sizes, strict=True)
        ]
        self._out_views = [
            np.frombuffer(b, dtype=np.float64, count=n)
            for b, n in zip(self._outs, self._out_sizes, strict=True)
        ]
        self._incref()
        self._mem = self._checkout()
        if self._mem < 0:
            raise CodegenError(f"{f}_checkout failed ({self._mem})")
        self._open = True

    def _symbol(self, name: str, restype: object, argtypes: list) -> object:
        try:
            fn = getattr(self.lib, name)
        except AttributeError as exc:
            raise CodegenError(f"{self.path} has no symbol {name}: not generated by CasADi?") from exc
        fn.restype = restype
        fn.argtypes = argtypes
        return fn

    def __call__(self, *inputs: np.ndarray) -> list[np.ndarray]:
        """Evaluate; returns copies of the outputs (raises on a non-zero status)."""
        outputs, status = self.call(*inputs)
        if status != 0:
            raise CodegenError(f"{self.name} returned status {status} (the solver failed)")
        return outputs

    def call(self, *inputs: np.ndarray) -> tuple[list[np.ndarray], int]:
        """Evaluate; returns copies of the outputs and the function's status (0: success)."""
        if not self._open:
            raise CodegenError(f"{self.path} is closed")
        for view, value, n in zip(self._in_views, inputs, self._in_sizes, strict=True):
            value = np.asarray(value, dtype=np.float64).ravel()
            if value.size != n:
                raise ValueError(f"inconsistent input: expected {n} values, received {value.size}")
            view[:] = value
        status = int(self._eval(self._arg, self._res, self._iw, self._w, self._mem))
        return [v.copy() for v in self._out_views], status

    def close(self) -> None:
        """Release the memory slot and the reference count."""
        if self._open:
            self._release(self._mem)
            self._decref()
            self._open = False

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        with contextlib.suppress(Exception):
            self.close()


def compile_function(function: ca.Function, out_dir: str | Path) -> CompiledFunction:
    """Generate, build and load ``function`` (the three steps in one call)."""
    return CompiledFunction(build(generate(function, out_dir)), function)
