"""One writer per run folder, and a new folder per run by default."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from thermo_casadi.cli import main
from thermo_casadi.errors import ConfigError
from thermo_casadi.pcr.runfolder import RunFolderLock, new_run_folder

HOLD_LOCK = (
    "import sys\n"
    "from thermo_casadi.pcr.runfolder import RunFolderLock\n"
    "lock = RunFolderLock(sys.argv[1], 'thermo-casadi run other.yaml')\n"
    "lock.acquire()\n"
    "print('locked', flush=True)\n"
    "sys.stdin.read()\n"
)


def test_new_run_folders_never_collide(tmp_path: Path) -> None:
    first = new_run_folder("standard 3-step/x", tmp_path)
    assert first.parent == tmp_path and first.name.endswith("_standard_3-step_x") and not first.exists()
    first.mkdir()
    second = new_run_folder("standard 3-step/x", tmp_path)
    assert second != first and second.name.startswith(first.name)


def test_a_folder_another_process_writes_into_is_refused_with_its_pid(
    tmp_path: Path, repo: Path, capsys: pytest.CaptureFixture
) -> None:
    folder = tmp_path / "run"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD_LOCK, str(folder)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        program = repo / "configs" / "pcr" / "two_step.yaml"
        assert main(["run", str(program), "--out", str(folder)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0
        assert f"{folder}: in use by another run (pid {holder.pid}" in err and "other.yaml" in err
        assert not (folder / "log.csv").exists()  # nothing of the other run touched
    finally:
        holder.communicate("")  # it exits, and the kernel drops its lock
    with RunFolderLock(folder):  # free again; nests within one process
        with RunFolderLock(folder):
            assert (folder / ".lock").exists()
        assert (folder / ".lock").exists()
    assert not (folder / ".lock").exists()


def test_a_file_is_not_a_run_folder(tmp_path: Path) -> None:
    (tmp_path / "notes.md").write_text("x")
    with pytest.raises(ConfigError, match=r"notes.md.*is a file; expected a folder"):
        RunFolderLock(tmp_path / "notes.md").acquire()
