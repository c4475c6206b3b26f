"""The identification package's public API is documented (numpydoc) and exported."""

from __future__ import annotations

import importlib
import inspect

import pytest

import thermo_casadi.identify as identify

MODULES = [
    "data",
    "fit",
    "functions",
    "ipopt",
    "job",
    "lm",
    "problem",
    "report",
    "result",
    "start",
    "stats",
    "synthetic",
]


def _public(module):
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
            continue
        if inspect.isfunction(obj) or inspect.isclass(obj):
            yield name, obj


@pytest.mark.parametrize("name", MODULES)
def test_every_public_function_and_class_has_a_docstring(name):
    module = importlib.import_module(f"thermo_casadi.identify.{name}")
    assert module.__doc__ and len(module.__doc__.strip()) > 20
    for attr, obj in _public(module):
        assert obj.__doc__ and obj.__doc__.strip(), f"{name}.{attr} has no docstring"
        if inspect.isfunction(obj) and len(inspect.signature(obj).parameters) > 3:
            assert "Parameters" in obj.__doc__ or "Returns" in obj.__doc__, (
                f"{name}.{attr}: numpydoc sections"
            )


def test_package_exports_exist():
    for name in identify.__all__:
        assert hasattr(identify, name), name
