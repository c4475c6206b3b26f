"""Build hook: the repository's ``configs/`` ship inside the package as ``thermo_casadi/configs/``.

The configs stay at the top of the repository (``configs/pcr/...``, the
paths the docs use); a wheel carries a copy, so ``thermo-casadi run
standard_3step`` works from any folder after a plain ``pip install .``
(``thermo_casadi/packaged.py`` finds either). Everything else is in
pyproject.toml.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

CONFIGS = Path(__file__).resolve().parent / "configs"


class BuildPyWithConfigs(build_py):
    """``build_py`` that also copies ``configs/`` into the built package."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return  # an editable install reads the checkout's configs/ directly
        target = Path(self.build_lib) / "thermo_casadi" / "configs"
        for src in sorted(CONFIGS.rglob("*")):
            if src.is_file() and not src.name.startswith(".") and "__pycache__" not in src.parts:
                dest = target / src.relative_to(CONFIGS)
                dest.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dest)


setup(cmdclass={"build_py": BuildPyWithConfigs})
