"""Generated C through ctypes equals the casadi.Function; integer sizes, fallback, missing compiler."""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from thermo_casadi.control import Gains, linearizing_pi, setpoint_steps, simulate_closed_loop
from thermo_casadi.control.codegen import (
    CtypesLaw,
    FunctionLaw,
    build_and_load,
    compile_library,
    compiled_or_fallback,
    find_compiler,
    generate_c,
    load_controller,
)
from thermo_casadi.control.law import ControllerOptions, build_controller
from thermo_casadi.errors import CodegenError
from thermo_casadi.model import default_model, paper_model

HAVE_CC = any(shutil.which(c) for c in ("cc", "gcc"))
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler on this machine")
GAINS = Gains(0.2107, 0.2242)


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Compile three variants once: model 4 passed, model 5 (m = 3, Newton) passed, model 4 baked."""
    if not HAVE_CC:
        pytest.skip("no C compiler")
    out = {}
    for key, model, opts in [
        ("m4", default_model(), {}),
        ("m5", paper_model(5), {"anti_windup": "back_calculation"}),
        ("baked", default_model(), {"parameters": "baked"}),
    ]:
        ctl = linearizing_pi(model, GAINS, 3.3, name=f"pi_{key}", **opts)
        compiled, manifest = build_and_load(ctl, tmp_path_factory.mktemp(key))
        out[key] = (ctl, compiled, manifest)
    yield out
    for _, compiled, _ in out.values():
        compiled.close()


def _random_inputs(ctl, n: int, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """Random set points, measurements, states and parameters, with saturated, zero and boundary cases."""
    r = rng.uniform(20.0, 110.0, n)
    y = rng.uniform(20.0, 115.0, n)
    z = rng.uniform(-10.0, 25.0, n)
    P = np.repeat(np.asarray(ctl.params).reshape(-1, 1), n, axis=1)
    if P.shape[0]:
        P[0] *= rng.uniform(0.5, 2.0, n)  # kc
        P[1] *= rng.uniform(0.5, 2.0, n)  # ti
        P[2] = rng.uniform(1.0, 3.5, n)  # v_max_v
        P[3] *= rng.uniform(0.5, 2.0, n)  # tracking time
    n_special = n // 10
    idx = rng.choice(n, size=5 * n_special, replace=False).reshape(5, n_special)
    y[idx[0]] = r[idx[0]]  # zero error
    z[idx[1]] = 0.0  # zero integral, zero error: demand exactly 0 (boundary at v = 0)
    y[idx[1]] = r[idx[1]]
    y[idx[2]] = r[idx[2]] + 80.0  # far too hot: saturated at 0 V
    y[idx[3]] = r[idx[3]] - 80.0  # far too cold: saturated at v_max_v
    # demand exactly at the upper limit: z = q(v_max_v) with zero error
    kc_ti = ctl.param_values
    v_lim = P[2, idx[4]] if P.shape[0] else np.full(n_special, ctl.v_max_v)
    u_lim = v_lim**2
    p = [kc_ti[k] for k in ctl.param_names if k.startswith("p")]
    q_lim = u_lim * (1 + sum(c * u_lim ** (i + 1) for i, c in enumerate(p)))
    y[idx[4]] = r[idx[4]]
    z[idx[4]] = q_lim
    return r, y, z, P


@needs_cc
@pytest.mark.parametrize("key", ["m4", "m5", "baked"])
def test_c_equals_casadi_on_10000_random_inputs(built: dict, key: str) -> None:
    ctl, compiled, _ = built[key]
    rng = np.random.default_rng(7)
    n = 10_000
    r, y, z, P = _random_inputs(ctl, n, rng)
    V, Z, D = (np.array(a) for a in ctl.function.map(n)(r[None], y[None], z[None], P))
    c_v, c_z, c_d = np.empty(n), np.empty(n), np.empty((6, n))
    for k in range(n):
        params = P[:, k] if P.shape[0] else None
        v, s, d = compiled(r[k], y[k], [z[k]], params)
        c_v[k], c_z[k], c_d[:, k] = v, s[0], d
    np.testing.assert_allclose(c_v, V[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c_z, Z[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c_d, D, rtol=1e-12, atol=1e-12)
    # the special cases were really exercised
    assert np.any(D[4] == 1) and np.any(D[4] == -1) and np.any(c_v == 0.0)
    assert np.any(np.isclose(c_v, P[2] if P.shape[0] else ctl.v_max_v, rtol=0, atol=1e-12))


@needs_cc
def test_integral_state_evolves_identically_over_a_long_closed_loop(built: dict) -> None:
    ctl, compiled, _ = built["m5"]
    plant = paper_model(5)
    r = setpoint_steps([25, 95, 55, 72, 95, 55, 72, 25] * 3, 12.0, plant.dt_s)  # ~290 s, 5000+ samples
    ref = simulate_closed_loop(plant, ctl, r)
    Ad, Bd = plant.discretise()
    x = ref.plant_state[0].copy()
    s = list(compiled.initial_state(r[0], x[-1] + plant.ambient_c))
    integral = [s[0]]
    for k in range(r.size):
        v, s, _ = compiled(r[k], x[-1] + plant.ambient_c, s)
        x = Ad @ x + Bd.ravel() * float(plant.q_of_v(v))
        integral.append(s[0])
    np.testing.assert_allclose(integral, ref.controller_state[:, 0], rtol=0, atol=1e-9)
    assert np.ptp(integral) > 5  # the integral really moved (through saturations both ways)


@needs_cc
def test_manifest_and_loading_from_the_directory(built: dict) -> None:
    ctl, _, manifest = built["m4"]
    assert manifest["casadi_int"] == "long long int"
    assert manifest["check"]["max_abs_difference"] <= 1e-12
    assert manifest["param_names"] == list(ctl.param_names)
    with load_controller(_dir_of(built, "m4")) as loaded:
        assert isinstance(loaded, CtypesLaw) and loaded.n_params == 7
        assert loaded.manifest["dt_s"] == 0.055 and loaded.manifest["v_max_v"] == 3.3
        assert loaded.diagnostic_names[4] == "saturation" and loaded.n_state == 1
        assert loaded(60.0, 58.0, [3.0])[0] == pytest.approx(ctl(60.0, 58.0, [3.0])[0], rel=1e-15)
        np.testing.assert_allclose(
            loaded.initial_state(70.0, 65.0), ctl.initial_state(70.0, 65.0), rtol=1e-15
        )


@needs_cc
def test_params_given_to_one_call_do_not_persist(built: dict) -> None:
    ctl, compiled, _ = built["m4"]
    p = np.array(ctl.params)
    p[2] = 2.0  # v_max_v
    assert compiled(95.0, 30.0, [0.0], p)[0] == 2.0
    assert compiled(95.0, 30.0, [0.0])[0] == 3.3  # back to the loaded defaults


def _dir_of(built: dict, key: str) -> Path:
    return built[key][1].path.parent


@needs_cc
def test_generated_header_declares_the_functions_and_long_long_int(built: dict) -> None:
    d = _dir_of(built, "m4")
    header = (d / "pi_m4.h").read_text()
    assert "#define casadi_int long long int" in header
    for sym in ("int pi_m4(", "int pi_m4_init(", "int pi_m4_work(", "int pi_m4_checkout(void)"):
        assert sym in header


@needs_cc
def test_params_of_the_wrong_length_are_refused(built: dict) -> None:
    _, compiled, _ = built["m4"]
    with pytest.raises(ValueError, match="expected 7 values, received 3"):
        compiled.set_params([1, 2, 3])


def test_missing_compiler_is_a_clear_error_and_the_fallback_is_announced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("CC", "/nonexistent/bin/cc")
    ctl = linearizing_pi(default_model(), GAINS, 3.5)
    with pytest.raises(CodegenError, match=r"no C compiler found \(tried '/nonexistent/bin/cc'\)"):
        find_compiler()
    code = generate_c(ctl, tmp_path)  # generating needs no compiler
    assert code.c_file.stat().st_size > 1000
    with pytest.raises(CodegenError, match="no C compiler found"):
        compile_library(code)
    with pytest.warns(RuntimeWarning, match="falling back to the casadi.Function 'thermo_pi'"):
        fallback = compiled_or_fallback(ctl, tmp_path / "x")
    assert isinstance(fallback, FunctionLaw) and fallback.backend == "casadi"
    v, s, d = fallback(60.0, 58.0, [3.0])
    assert v == ctl(60.0, 58.0, [3.0])[0] and len(s) == 1 and len(d) == 6


@needs_cc
def test_compiler_errors_are_reported(tmp_path: Path) -> None:
    ctl = linearizing_pi(default_model(), GAINS, 3.5)
    code = generate_c(ctl, tmp_path)
    code.c_file.write_text(code.c_file.read_text() + "\nthis is not C;\n")
    with pytest.raises(CodegenError, match=r"compiling .* failed"):
        compile_library(code)


def test_loading_a_directory_without_a_library(tmp_path: Path) -> None:
    ctl = build_controller(default_model(), GAINS, 3.5, ControllerOptions(name="only_c"))
    build_and_load(ctl, tmp_path, compile=False)
    with pytest.raises(CodegenError, match="no library was compiled"):
        load_controller(tmp_path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        backend = load_controller(tmp_path, fallback=ctl)
    assert isinstance(backend, FunctionLaw)
    assert any("falling back" in str(w.message) for w in caught)
    with pytest.raises(CodegenError, match="not found"):
        CtypesLaw(tmp_path / "libnothing.so", "nothing")


@needs_cc
@pytest.mark.parametrize("key", ["m4", "m5"])
def test_compiled_law_is_fail_safe_on_a_nan_measurement(built: dict, key: str) -> None:
    _, compiled, _ = built[key]
    v, s, _ = compiled(60.0, float("nan"), [4.0])
    assert v == 0.0 and s == [4.0]
