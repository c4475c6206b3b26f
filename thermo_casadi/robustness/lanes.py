"""The controller law's CasADi instructions as C over a group of chips ("lanes"), for SIMD.

CasADi's generated C evaluates the law for one chip through pointer
arguments, which a compiler cannot vectorise across chips.
:func:`lane_law_source` reads the same ``SXFunction`` instruction by
instruction and writes two C functions for ``c/batch_loop.c``'s lane path:

- ``tcb_law_pre``: the values that depend on the law's parameters only (e.g.
  ``exp(-dt / tau)``), once per chip, in scalar code;
- ``tcb_law_lanes``: everything else, one statement per instruction inside a
  ``#pragma omp simd`` loop over the lanes.

Each statement is the C operation CasADi's code generator writes for that
instruction (``fmin`` / ``fmax`` as glibc's ``minsd`` / ``maxsd`` with the C99
NaN rule, comparisons as 0/1, ``and`` / ``or`` / ``not`` as exact arithmetic
on 0 and 1), so with no FMA contraction every lane computes what the
generated C computes for that chip. A law with an instruction not in
:data:`_BINARY` / :data:`_LOGIC` / :data:`_UNARY` (or a transcendental that
depends on the measurement) gets no lane path: the loop then runs it chip by
chip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

#: Law inputs (``ControlLaw.function``): set point, measurement, state, parameters.
_SP, _TEMP, _STATE, _PARAMS = 0, 1, 2, 3

#: Binary instructions: C over operands ``a`` and ``b`` (CasADi's code generator's operations).
_BINARY = {
    ca.OP_ADD: "({a}+{b})",
    ca.OP_SUB: "({a}-{b})",
    ca.OP_MUL: "({a}*{b})",
    ca.OP_DIV: "({a}/{b})",
    ca.OP_LT: "({a}<{b}?1.:0.)",
    ca.OP_LE: "({a}<={b}?1.:0.)",
    ca.OP_EQ: "({a}=={b}?1.:0.)",
    ca.OP_NE: "({a}!={b}?1.:0.)",
    ca.OP_IF_ELSE_ZERO: "({a}!=0.?{b}:0.)",
    ca.OP_FMIN: "tcb_fmin({a},{b})",
    ca.OP_FMAX: "tcb_fmax({a},{b})",
}
#: Logic on truth values that are exactly 0 or 1, as arithmetic (exact on 0 and 1): nested
#: conditionals there become boolean selects that gcc 12 does not vectorise.
_LOGIC = {
    ca.OP_AND: "({a}*{b})",
    ca.OP_OR: "({a}+{b}-{a}*{b})",
    ca.OP_NOT: "(1.-{a})",
}
#: Instructions whose result is a truth value, 0 or 1.
_TRUTH = {ca.OP_LT, ca.OP_LE, ca.OP_EQ, ca.OP_NE, ca.OP_AND, ca.OP_OR, ca.OP_NOT}
#: Unary instructions that vectorise exactly (IEEE operations, no libm call).
_UNARY = {
    ca.OP_NEG: "(-{a})",
    ca.OP_SQ: "({a}*{a})",
    ca.OP_TWICE: "(2.*{a})",
    ca.OP_FABS: "fabs({a})",
    ca.OP_SQRT: "sqrt({a})",
}
#: libm calls allowed on parameter-only values (computed once per chip, in scalar code).
_SCALAR_ONLY = {
    ca.OP_EXP: "exp({a})",
    ca.OP_LOG: "log({a})",
    ca.OP_POW: "pow({a},{b})",
}

#: ``fmin`` / ``fmax`` as glibc computes them on x86-64 (``minsd`` / ``maxsd``, then the C99 NaN
#: rule: a NaN operand gives the other one), written so a compiler vectorises them.
_HELPERS = """static inline double tcb_fmin(double x, double y) { return x < y ? x : (y != y ? x : y); }
static inline double tcb_fmax(double x, double y) { return x > y ? x : (y != y ? x : y); }
"""


#: The two functions around the generated statements.
_TEMPLATE = """{helpers}#define LAW_NP {n_params}
#define LAW_NH {n_hoisted}
/* the law's parameter-only values, per lane (once per chip) */
static void tcb_law_pre(const double (*restrict p)[TCB_GROUP], double (*restrict pre)[TCB_GROUP]) {{
  for (int l = 0; l < TCB_GROUP; ++l) {{
{pre}
  }}
}}
/* the law, every lane at once */
static inline void tcb_law_lanes(const double* restrict sp, const double* restrict temp,
                                 const double (*restrict z)[TCB_GROUP],
                                 const double (*restrict pre)[TCB_GROUP],
                                 double* restrict vout, double (*restrict zout)[TCB_GROUP],
                                 double (*restrict dout)[TCB_GROUP]) {{
#pragma omp simd
  for (int l = 0; l < TCB_GROUP; ++l) {{
{body}
  }}
}}
"""


@dataclass(frozen=True)
class _Value:
    """A work-vector value: its C expression, whether it takes the parameters only, whether it is 0 or 1."""

    expr: str
    param_only: bool
    truth: bool = False


def _constant(value: float) -> _Value:
    if math.isnan(value):
        return _Value("NAN", True)
    if math.isinf(value):
        return _Value("INFINITY" if value > 0 else "(-INFINITY)", True)
    return _Value(f"({value!r})", True, value in (0.0, 1.0))


def lane_law_source(function: ca.Function) -> str | None:
    """C of the law over ``TCB_GROUP`` lanes, or ``None`` if the law has an instruction it cannot run so.

    Parameters
    ----------
    function
        The law, ``(sp, temperature, state, parameters) -> (command, next state, diagnostics)``.

    Returns
    -------
    str or None
        ``tcb_law_pre`` and ``tcb_law_lanes`` (and ``LAW_NP`` / ``LAW_NH``), to put before
        ``batch_loop.c`` with ``TCB_GROUP`` (the lane count) and ``TCB_LANES`` defined.
    """
    f = function if function.is_a("SXFunction") else function.expand()
    work: dict[int, _Value] = {}  # work-vector slot -> its current value
    pre: list[str] = []  # scalar code per lane: the parameter-only values
    body: list[str] = []  # the lane loop's code
    hoisted: dict[str, int] = {}

    def in_lanes(value: _Value) -> str:
        """``value`` as the lane loop reads it: a parameter-only name from the per-chip table."""
        if not value.param_only or value.expr.startswith("(") or value.expr in ("NAN", "INFINITY"):
            return value.expr
        if value.expr not in hoisted:
            hoisted[value.expr] = len(hoisted)
            pre.append(f"    pre[{hoisted[value.expr]}][l] = {value.expr};")
        return f"pre[{hoisted[value.expr]}][l]"

    def as_truth(expr: str, value: _Value) -> str:
        return expr if value.truth else f"({expr}!=0.?1.:0.)"

    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        ins, outs = f.instruction_input(k), f.instruction_output(k)
        name = f"v{k}"
        if op == ca.OP_CONST:
            work[outs[0]] = _constant(float(f.instruction_constant(k)))
            continue
        if op == ca.OP_INPUT:
            which, nz = ins
            if which == _PARAMS:
                pre.append(f"    const double {name} = p[{nz}][l];")
                work[outs[0]] = _Value(name, True)
            else:
                source = {_SP: "sp[l]", _TEMP: "temp[l]", _STATE: f"z[{nz}][l]"}[which]
                body.append(f"    const double {name} = {source};")
                work[outs[0]] = _Value(name, False)
            continue
        if op == ca.OP_OUTPUT:
            which, nz = outs
            target = {0: "vout[l]", 1: f"zout[{nz}][l]", 2: f"dout[{nz}][l]"}[which]
            body.append(f"    {target} = {in_lanes(work[ins[0]])};")
            continue
        args = [work[slot] for slot in ins]
        param_only = all(a.param_only for a in args)
        template = _BINARY.get(op) or _LOGIC.get(op) or _UNARY.get(op)
        if template is None:
            template = _SCALAR_ONLY.get(op)
            if template is None or not param_only:
                return None  # not exactly vectorisable: the chip-by-chip path runs this law
        exprs = [a.expr if param_only else in_lanes(a) for a in args]
        if op in _LOGIC:
            exprs = [as_truth(e, a) for e, a in zip(exprs, args, strict=True)]
        code = template.format(a=exprs[0], b=exprs[1] if len(exprs) > 1 else "")
        (pre if param_only else body).append(f"    const double {name} = {code};")
        work[outs[0]] = _Value(name, param_only, op in _TRUTH)
    return _TEMPLATE.format(
        helpers=_HELPERS,
        n_params=function.size1_in(_PARAMS),
        n_hoisted=max(1, len(hoisted)),
        pre="\n".join(pre),
        body="\n".join(body),
    )
