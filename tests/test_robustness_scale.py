"""Robustness at scale: the loop shipped as bytes, ~1 s chunks, records streamed to disk, flat memory."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tracemalloc
from pathlib import Path

import pytest

from thermo_casadi.cache import CacheError
from thermo_casadi.cli import main
from thermo_casadi.pcr.program import program_from_dict
from thermo_casadi.robustness import compiled, execute
from thermo_casadi.robustness.controller import build_from_recipe, resolve_controller
from thermo_casadi.robustness.evaluate import Spec
from thermo_casadi.robustness.execute import ChunkPlanner, ChunkResult
from thermo_casadi.robustness.ship import LibraryShipment, install_library, pack_library
from thermo_casadi.robustness.spread import batch_from_spread, draws_from_spread, load_spread
from thermo_casadi.robustness.study import StudySettings, run_study

REPO = Path(__file__).resolve().parents[1]
SPREAD = REPO / "configs" / "robustness" / "paper_batch.yaml"
SHORT = {
    "name": "short",
    "stages": [{"steps": [{"temperature_c": 60, "hold_s": 3.5}, {"temperature_c": 90, "hold_s": 3.5}]}],
}


def test_draws_made_in_parts_are_the_batch_made_at_once():
    spec = load_spread(SPREAD)
    draws = draws_from_spread(spec, 40, seed=3)
    whole = batch_from_spread(spec, 40, seed=3)
    parts = [draws.part(i, min(i + 7, 40)).make() for i in range(0, 40, 7)]
    assert [p for _, params, _ in parts for p in params] == list(whole.parameters)
    assert [c.seed for chips, _, _ in parts for c in chips] == [c.seed for c in whole.chips]


def test_top_up_draws_are_new_chips_with_their_own_indices_and_seeds():
    spec = load_spread(SPREAD)
    first = draws_from_spread(spec, 10, seed=3)
    more = draws_from_spread(spec, 4, seed=3, round_=1, start=10)
    _, p0, _ = first.make()
    _, p1, _ = more.make()
    assert [p["index"] for p in p1] == [10, 11, 12, 13]
    assert not {p["seed"] for p in p0} & {p["seed"] for p in p1}
    assert p1[0]["b2"] != p0[0]["b2"]  # its own generator, not a repeat of the batch's first draws


def test_the_planner_starts_with_a_pilot_then_sizes_chunks_to_the_target_time():
    planner = ChunkPlanner(10_000, workers=2, target_s=1.0, pilot=16)
    assert planner.next() == (0, 16)
    planner.observe(16, 16 * 0.004)  # 4 ms a chip
    start, end = planner.next()
    assert (start, end - start) == (16, 250)  # 1 s / 4 ms
    fixed = ChunkPlanner(10, fixed=4)
    assert [fixed.next(), fixed.next(), fixed.next(), fixed.next()] == [(0, 4), (4, 8), (8, 10), None]


def test_the_last_chunks_are_shared_between_the_workers():
    planner = ChunkPlanner(300, workers=2, target_s=1.0, pilot=16)
    planner.observe(100, 0.1)  # 1 ms a chip: 1,000 a chunk, more than is left
    assert planner.next() == (0, 150)


def test_the_pilot_chunks_cost_is_dropped_once_a_sized_chunk_is_back():
    planner = ChunkPlanner(10_000, workers=2, target_s=1.0, pilot=16)
    planner.observe(16, 16 * 0.008)  # a worker's first chunk: the library load doubles 16 chips' cost
    assert planner.next() == (0, 125)
    planner.observe(125, 125 * 0.004)
    assert planner.per_chip_s == pytest.approx(0.004)
    assert planner.next() == (125, 375)


def test_the_tail_is_not_cut_into_chunks_smaller_than_a_pilot():
    planner = ChunkPlanner(1_000, workers=2, target_s=1.0, pilot=16)
    planner.observe(500, 0.5)  # 1 ms a chip: 1,000 a chunk, more than is left
    sizes = []
    while (span := planner.next()) is not None:
        sizes.append(span[1] - span[0])
    assert sum(sizes) == 1_000 and min(sizes[:-1]) >= 16, sizes


def test_a_shipped_library_is_checked_and_installed_where_no_compiler_is(tmp_path, monkeypatch):
    recipe = resolve_controller("default")
    law = build_from_recipe(recipe)
    shipment = pack_library(law)  # the client's cache
    assert shipment is not None and shipment.data[:4] == b"\x7fELF"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "worker"))  # a worker: empty cache, no gcc
    monkeypatch.setattr(shutil, "which", lambda _name: None)
    mid = len(shipment.data) // 2
    tampered = shipment.data[:mid] + bytes([shipment.data[mid] ^ 0xFF]) + shipment.data[mid + 1 :]
    forged = LibraryShipment(shipment.name, shipment.sha256, tampered)
    with pytest.raises(CacheError, match="SHA-256"):
        install_library(forged)
    with pytest.raises(CacheError, match="name"):
        install_library(LibraryShipment("../x.so", shipment.sha256, shipment.data))
    with pytest.raises(compiled.BatchBuildError, match="no C compiler"):
        compiled.batch_library(law)  # nothing there yet, and nothing to build it with
    path = install_library(shipment)
    assert path.parent == tmp_path / "worker" / "thermo_casadi" / "batch"
    assert (path.parent.stat().st_mode & 0o777) == 0o700
    assert compiled.batch_library(law) == path  # found: the worker compiles nothing


def test_the_chunk_code_imports_without_matplotlib_or_the_identification_package():
    """A Dask worker imports the study's modules (a LocalCluster's also re-imports the main script).

    Matplotlib was ~0.4 s of each worker's start and of a ``dask scheduler``'s first task, the
    identify package (for one dict of compiler options) ~0.09 s more.
    """
    code = "import sys, thermo_casadi.robustness.study; print([m for m in sys.modules if 'matplotlib' in m])"
    code += "; print([m for m in sys.modules if m.startswith('thermo_casadi.identify')])"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.split() == ["[]", "[]"]


def _fake_chunks(monkeypatch):
    """``run_chunk`` without simulating: records shaped like real ones, one per draw (flat cost)."""
    real = execute.run_chunk(
        execute.make_tasks(
            resolve_controller("default"),
            program_from_dict(SHORT),
            [(0, batch_from_spread(load_spread(SPREAD), 1, seed=1).chips[0])],
            Spec(),
            {},
            chunk_size=1,
        )[0]
    ).records()[0]

    def fake(task, shipment=None):
        start = task.chips.start
        records = [
            {**real, "index": start + k, "overshoot_c": 0.0, "hold_error_c": 0.001 * ((start + k) % 97)}
            for k in range(task.chips.size)
        ]
        return ChunkResult.of(records, [], 0.0005 * task.chips.size, task.chips.size)

    monkeypatch.setattr(execute, "run_chunk", fake)


def _peak_bytes(tmp_path, n: int) -> int:
    draws = draws_from_spread(load_spread(SPREAD), n, seed=1)
    settings = StudySettings(spec=Spec(), workers=1, plots=False)
    tracemalloc.start()
    try:
        run_study(
            resolve_controller("default"),
            program_from_dict(SHORT),
            draws,
            tmp_path / str(n),
            settings,
            log=lambda _: None,
        )
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_studys_memory_does_not_grow_with_its_chips(tmp_path, monkeypatch):
    _fake_chunks(monkeypatch)
    small, big = _peak_bytes(tmp_path, 2_000), _peak_bytes(tmp_path, 20_000)
    # what must grow: the draws (3 floats) and the summary's arrays (5 floats) per chip, ~64 bytes;
    # a record kept per chip (~1.5 kB) would add ~27 MB here
    assert big - small < 150 * 18_000, (small, big)
    lines = (tmp_path / "20000" / "samples.jsonl").read_text(encoding="utf-8").splitlines()
    assert [json.loads(line)["index"] for line in lines] == list(range(20_000))
    data = json.loads((tmp_path / "20000" / "robustness.json").read_text(encoding="utf-8"))
    assert data["samples_run"] == 20_000 and "samples" not in data and data["complete"] is True
    assert data["worst"]["index"] == 96  # the worst hold error, the lowest index of the ties


def test_samples_is_the_chip_count_run_rejected_draws_are_replaced(tmp_path, capsys):
    spread = tmp_path / "wide.yaml"
    # a gain spread so wide that some draws have a gain <= 0 and are rejected by the check
    spread.write_text(
        "plant: paper_model4\nparameters:\n  b2: {relative: 3.0}\n  b1: {relative: 3.0}\n", encoding="utf-8"
    )
    program = tmp_path / "short.yaml"
    program.write_text(json.dumps(SHORT), encoding="utf-8")
    out = tmp_path / "out"
    args = ["robustness", "--spread", str(spread), "--program", str(program), "--samples", "12"]
    assert main([*args, "--seed", "1", "--workers", "1", "--no-plots", "--out", str(out)]) == 0
    data = json.loads((out / "robustness.json").read_text(encoding="utf-8"))
    lines = (out / "samples.jsonl").read_text(encoding="utf-8").splitlines()
    assert data["rejected"], "the spread should reject some draws"
    assert data["samples_requested"] == 12 and data["samples_run"] == 12 and len(lines) == 12
    rejected = {r["index"] for r in data["rejected"]}
    ran = [json.loads(line)["index"] for line in lines]
    assert not rejected & set(ran) and ran == sorted(ran)
    assert (
        f"samples: 12 asked for, 12 run, {len(rejected)} draws rejected" in (out / "summary.txt").read_text()
    )


@pytest.mark.slow
def test_a_study_on_a_shell_started_scheduler_and_two_workers_equals_the_in_process_run(tmp_path):
    """``dask scheduler`` + 2 ``dask worker`` processes, as the docs start them; killed at the end."""
    pytest.importorskip("dask.distributed")
    from thermo_casadi.robustness.shell_cluster import shell_cluster

    program = tmp_path / "short.yaml"
    program.write_text(json.dumps(SHORT), encoding="utf-8")
    common = ["robustness", "--spread", str(SPREAD), "--program", str(program), "--samples", "6"]
    common += ["--seed", "2", "--chunk-size", "2", "--no-plots"]
    assert main([*common, "--workers", "1", "--out", str(tmp_path / "here")]) == 0
    # the workers: their own empty cache and no C compiler on PATH, so the loop they run is the shipped one
    env = {
        **os.environ,
        "XDG_CACHE_HOME": str(tmp_path / "worker_cache"),
        "PATH": str(Path(sys.executable).parent),
    }
    with shell_cluster(2, tmp_path / "cluster", worker_env=env) as address:
        assert main([*common, "--scheduler", address, "--out", str(tmp_path / "there")]) == 0
        pids = _cluster_pids(address)
    assert pids and not [p for p in pids if _alive(p)]  # every worker process is gone
    here, there = (json.loads((tmp_path / d / "robustness.json").read_text()) for d in ("here", "there"))
    ex = there.pop("execution")
    assert ex["mode"] == "dask" and ex["scheduler"] == address and ex["workers"] == 2 and ex["shipped"]
    assert ex["threads"].startswith("pinned to 1 in 2 workers")
    here.pop("execution")
    for d in (here, there):
        d["worst"].pop("plant_file")
    assert here == there
    assert (tmp_path / "here" / "samples.jsonl").read_text() == (
        tmp_path / "there" / "samples.jsonl"
    ).read_text()
    shipped = list((tmp_path / "worker_cache" / "thermo_casadi" / "batch").glob("*-libbatch.so"))
    assert [p.name for p in shipped] == [
        compiled.batch_library(build_from_recipe(resolve_controller("default"))).name
    ]


def _cluster_pids(address: str) -> list[int]:
    from dask.distributed import Client

    with Client(address, timeout="10s") as client:
        # the chunks passed through the scheduler unread: it imported no more of thermo_casadi than this
        on_scheduler = client.run_on_scheduler(
            lambda: sorted(m for m in __import__("sys").modules if m.startswith("thermo_casadi"))
        )
        assert on_scheduler == [f"thermo_casadi{m}" for m in ("", ".robustness", ".robustness.remote")]
        # the docs' settings: no profiler (its history grows a worker), slower idle monitors (CPU)
        wanted = dict(execute.CLUSTER_CONFIG)

        def settings() -> dict:
            return {k: __import__("dask").config.get(k) for k in wanted}

        assert list(client.run(settings).values()) == [wanted] * 2
        assert client.run_on_scheduler(settings) == wanted
        return list(client.run(os.getpid).values())


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/stat").is_file() and Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
