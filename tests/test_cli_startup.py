"""``thermo-casadi --help`` and ``COMMAND --help`` load nothing heavy; the parser's choices match the code.

No timing here (see ``docs/architecture.md`` for the measured start-up): the
tests check *which* modules a fresh interpreter has loaded after building
the parser and printing help, which is what makes start-up fast.
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import pytest

from thermo_casadi.cli import build_parser, choices

HEAVY = ("casadi", "matplotlib", "numpy", "scipy", "yaml", "serial", "control", "dask", "PIL", "tkinter")
COMMANDS = sorted(build_parser()._subparsers._group_actions[0].choices)  # type: ignore[union-attr]

PROBE = """
import contextlib, io, json, sys
from thermo_casadi.cli import main
argv = json.loads(sys.argv[1])
with contextlib.redirect_stdout(io.StringIO()) as out:
    try:
        main(argv)
    except SystemExit:
        pass
heavy = sorted({m.split('.')[0] for m in sys.modules} & set(json.loads(sys.argv[2])))
print(json.dumps({"heavy": heavy, "help": len(out.getvalue())}))
"""


HELPS = [["--help"], ["--version"]] + [[c, "--help"] for c in COMMANDS]


@pytest.mark.parametrize("argv", HELPS, ids=" ".join)
def test_help_imports_nothing_heavy(argv: list[str]) -> None:
    proc = subprocess.run(
        [sys.executable, "-c", PROBE, json.dumps(argv), json.dumps(HEAVY)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    seen = json.loads(proc.stdout.splitlines()[-1])
    assert seen["heavy"] == [], f"{' '.join(argv)} loaded {seen['heavy']}"
    assert seen["help"] > 20 or argv == ["--version"]  # it did print the help


@pytest.mark.parametrize(("here", "module", "there"), choices.SOURCES, ids=lambda x: str(x))
def test_the_parsers_choices_are_the_codes(here: str, module: str, there: str) -> None:
    source = getattr(importlib.import_module(module), there)
    assert getattr(choices, here) == (tuple(source) if isinstance(source, tuple | list) else source)


def test_version_prints_the_installed_version(capsys: pytest.CaptureFixture) -> None:
    import thermo_casadi
    from thermo_casadi.cli import main

    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0 and capsys.readouterr().out == f"thermo-casadi {thermo_casadi.__version__}\n"
    assert thermo_casadi.__version__.count(".") >= 2
