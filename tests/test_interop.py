"""The model handed to python-control and scipy.signal, and back: same poles, zeros, gain, ZOH."""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable
from types import ModuleType

import numpy as np
import pytest

from thermo_casadi.errors import ConfigError, MissingDependency
from thermo_casadi.model import HammersteinModel, Structure, paper_model

# the 'interop' extra (.ci/run and the README's test command install it); looked up without importing
# it: python-control and scipy.signal take a second or two to import, paid by every xdist worker at
# collection when imported here, and only by the worker that runs these tests from the fixtures below
for _package, _name in (("control", "python-control"), ("scipy", "scipy")):
    if importlib.util.find_spec(_package) is None:
        pytest.skip(f"{_name} missing: pip install '.[interop]'", allow_module_level=True)


@pytest.fixture(scope="module")
def control() -> ModuleType:
    """python-control."""
    return importlib.import_module("control")


@pytest.fixture(scope="module")
def scipy_signal() -> ModuleType:
    """scipy.signal."""
    return importlib.import_module("scipy.signal")


#: no zero (1), input v (2), the paper's choice (4), a cubic input polynomial (5)
MODELS = [paper_model(1), paper_model(2), paper_model(4), paper_model(5)]


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_to_control_keeps_poles_zeros_dc_gain_and_names(model: HammersteinModel, control: ModuleType) -> None:
    sys_ss = model.to_control()
    assert np.allclose(np.sort_complex(control.poles(sys_ss)), np.sort_complex(model.poles()), rtol=1e-12)
    assert np.allclose(np.sort_complex(control.zeros(sys_ss)), np.sort_complex(model.zeros()), rtol=1e-9)
    assert control.dcgain(sys_ss) == pytest.approx(model.dc_gain(), rel=1e-12)
    assert sys_ss.input_labels == ["q"] and sys_ss.output_labels == ["temperature_rise_c"]
    assert sys_ss.name == model.name
    tf = model.to_control(form="tf")
    assert control.dcgain(tf) == pytest.approx(model.dc_gain(), rel=1e-12)
    num, den = model.transfer_function()
    assert np.allclose(np.asarray(tf.den[0][0], float), den) and np.allclose(
        np.trim_zeros(np.asarray(tf.num[0][0], float), "f"), np.trim_zeros(num, "f")
    )


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_discretisation_is_control_c2d_and_scipy_cont2discrete(
    model: HammersteinModel, control: ModuleType, scipy_signal: ModuleType
) -> None:
    Ad, Bd = model.discretise()
    by_control = control.c2d(model.to_control(), model.dt_s, "zoh")
    assert np.allclose(by_control.A, Ad, atol=1e-14)
    assert np.allclose(by_control.B.ravel(), np.ravel(Bd), atol=1e-14)
    discrete = model.to_control(discrete=True)
    assert discrete.dt == model.dt_s and np.array_equal(discrete.A, Ad)
    A, B, C, D = model.to_scipy().A, model.to_scipy().B, model.to_scipy().C, model.to_scipy().D
    Ad2, Bd2, *_ = scipy_signal.cont2discrete((A, B, C, D), model.dt_s, method="zoh")
    assert np.allclose(Ad2, Ad, atol=1e-13) and np.allclose(Bd2.ravel(), np.ravel(Bd), atol=1e-13)
    sd = model.to_scipy(discrete=True)
    assert sd.dt == model.dt_s and np.array_equal(sd.A, Ad)


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")  # ss2zpk on a zero-free numerator
@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_to_scipy_keeps_poles_zeros_and_dc_gain(model: HammersteinModel, scipy_signal: ModuleType) -> None:
    s = model.to_scipy()
    zeros, poles, _ = scipy_signal.ss2zpk(s.A, s.B, s.C, s.D)
    assert np.allclose(np.sort_complex(poles), np.sort_complex(model.poles()), rtol=1e-10)
    assert np.allclose(np.sort_complex(zeros), np.sort_complex(model.zeros()), rtol=1e-8)
    assert float(-(s.C @ np.linalg.solve(s.A, s.B))[0, 0]) == pytest.approx(model.dc_gain(), rel=1e-12)


def test_the_discrete_system_reproduces_the_models_simulation_with_its_delay(control: ModuleType) -> None:
    model = paper_model(4).replace(structure=Structure(2, 2, "v2", True, delay=3))
    v = np.concatenate([np.zeros(5), np.full(60, 2.5), np.full(40, 1.0)])
    sim = model.simulate(v, x0="zero")
    q = model.q_of_v(v)  # the nonlinearity is not carried: feed q
    resp = control.forced_response(model.to_control(discrete=True), U=q, T=np.arange(v.size) * model.dt_s)
    assert np.allclose(resp.outputs + model.ambient_c, sim.temperature_c, atol=1e-10)
    assert model.to_control(discrete=True).nstates == 2 + 3
    with pytest.warns(UserWarning, match="delay of 3 samples is not carried in continuous time"):
        assert model.to_control().nstates == 2


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_from_control_round_trips_the_parameters(model: HammersteinModel) -> None:
    p = [model.params[k] for k in model.structure.p_names]
    for form in ("ss", "tf"):
        back = HammersteinModel.from_control(
            model.to_control(form=form), input=model.structure.input, p=p, ambient_c=model.ambient_c
        )
        assert back.structure == model.structure and back.name == model.name
        for key, value in model.params.items():
            assert back.params[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


def test_from_control_of_a_hand_written_transfer_function(control: ModuleType) -> None:
    # 8 C per unit q, poles at -1 and -10, a zero at -2 (b1 s + b2 over s^2 + 11 s + 10)
    g = control.tf([40.0, 80.0], [1.0, 11.0, 10.0], name="hand")
    m = HammersteinModel.from_control(g, input="v", dt_s=0.01)
    assert m.structure == Structure(2, 1, "v", True) and m.name == "hand"
    assert m.dc_gain() == pytest.approx(8.0) and np.allclose(np.sort(m.poles().real), [-10.0, -1.0])
    assert m.zeros() == pytest.approx([-2.0])
    assert HammersteinModel.from_control(control.tf([5.0], [1.0, 2.0])).structure.zero is False


@pytest.mark.parametrize(
    ("system", "message"),
    [
        (lambda c: c.tf([1.0], [1.0, 1.0], dt=0.1), "is discrete"),
        (lambda c: c.tf([1.0, 0.0], [1.0, 1.0]), "not strictly proper"),
        (lambda c: c.ss(np.eye(2) * -1, np.eye(2), np.eye(2), 0), "2 inputs and 2 outputs"),
        (lambda c: "not a system", "expected a control.StateSpace"),
    ],
    ids=lambda v: v if isinstance(v, str) else None,
)
def test_from_control_refuses_what_is_not_a_continuous_siso_lag(
    system: Callable[[ModuleType], object], message: str, control: ModuleType
) -> None:
    with pytest.raises(ConfigError, match=message):
        HammersteinModel.from_control(system(control))


def test_missing_packages_give_one_clear_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "control", None)  # import control now fails
    monkeypatch.setitem(sys.modules, "scipy.signal", None)
    with pytest.raises(MissingDependency, match=r"needs control: pip install 'thermo_casadi\[interop\]'"):
        paper_model(4).to_control()
    with pytest.raises(MissingDependency, match="needs scipy"):
        paper_model(4).to_scipy()
