"""The identification package exports what its ``__all__`` promises."""

from __future__ import annotations

import thermo_casadi.identify as identify


def test_package_exports_exist():
    for name in identify.__all__:
        assert hasattr(identify, name), name
