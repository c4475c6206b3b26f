"""Every public module, class, function and method of the package has a docstring (numpydoc)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import thermo_casadi

MODULES = sorted(
    m.name
    for m in pkgutil.walk_packages(thermo_casadi.__path__, "thermo_casadi.")
    if not m.name.endswith("__main__")
)


def _public(module):
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
            continue
        if inspect.isfunction(obj):
            yield name, obj
        elif inspect.isclass(obj):
            yield name, obj
            for meth_name, meth in vars(obj).items():
                if not meth_name.startswith("_") and inspect.isfunction(meth):
                    yield f"{name}.{meth_name}", meth


@pytest.mark.parametrize("name", MODULES)
def test_public_api_is_documented(name: str) -> None:
    module = importlib.import_module(name)
    assert module.__doc__ and len(module.__doc__.strip()) > 20, f"{name} has no module docstring"
    for attr, obj in _public(module):
        assert obj.__doc__ and obj.__doc__.strip(), f"{name}.{attr} has no docstring"
        if inspect.isfunction(obj) and "." not in attr and len(inspect.signature(obj).parameters) > 3:
            assert "Parameters" in obj.__doc__ or "Returns" in obj.__doc__, (
                f"{name}.{attr}: numpydoc sections"
            )
