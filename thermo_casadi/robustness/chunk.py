"""One chunk of a batch: its task (picklable, runs anywhere), what it sends back, and running it.

:func:`run_chunk` makes the chunk's chips from their draws, simulates them
together in the compiled loop, computes each chip's figures and encodes their
``samples.jsonl`` lines, so the client only appends text. It is what a Dask
worker runs (through :mod:`.remote`) and what :mod:`.execute` calls in this
process.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from typing import Any

from ..board.simconfig import sim_config_from_reader
from ..config import ConfigReader
from ..pcr.program import program_from_dict
from .batch import FIGURE_COLUMNS, simulate_batch
from .controller import ControllerRecipe, build_from_recipe
from .evaluate import Spec, chip_figures
from .ship import LibraryShipment, install_library
from .spread import Draws
from .stream import encode_records

#: A chunk's chips: draws made on the worker, or ``(index, plant mapping, parameters)`` made already.
ChunkChips = Draws | tuple[tuple[int, dict[str, Any], dict[str, Any]], ...]


@dataclass(frozen=True)
class ChunkTask:
    """One chunk: a few chips, and everything needed to run them anywhere (picklable).

    Attributes
    ----------
    recipe
        The controller.
    program
        The program as its mapping.
    chips
        The chunk's draws (:class:`~thermo_casadi.robustness.spread.Draws`, made into chips on the
        worker), or ``(index, plant file mapping, parameters)`` per chip.
    spec
        The spec chips are judged against.
    min_times
        ``[(from_c, to_c, seconds)]``: the minimum times on the controller's model.
    final_hold_s
        Length of a final ``hold_s: 0`` step.
    fan_policy
        The loop's fan policy.
    band_c
        Settling band in C.
    """

    recipe: ControllerRecipe
    program: dict[str, Any]
    chips: ChunkChips
    spec: Spec
    min_times: tuple[tuple[float, float, float], ...]
    final_hold_s: float = 10.0
    fan_policy: str = "always_on"
    band_c: float = 0.5


@dataclass(frozen=True)
class ChunkResult:
    """What a chunk sends back: its chips' ``samples.jsonl`` lines, encoded where the chunk ran.

    The client only appends ``lines`` to the file and adds up the counts, so
    its work per chip (unpickling a record, encoding it) is done on the
    workers, in parallel.

    Attributes
    ----------
    lines
        ``{index, **figures, trip, parameters}`` per chip that ran, as JSON lines in index order
        (:func:`~thermo_casadi.robustness.stream.encode_records`).
    chips
        Chips in ``lines``.
    in_spec
        Of them, chips in spec.
    rejected
        The chunk's draws that were not run, ``{index, reason, parameters}``.
    compute_s
        Wall time of the chunk on its worker (making, simulating, judging the chips, encoding the lines).
    draws
        Draws the chunk covered (chips run + rejected).
    """

    lines: str
    chips: int
    in_spec: int
    rejected: list[dict[str, Any]]
    compute_s: float
    draws: int

    @classmethod
    def of(
        cls, records: list[dict[str, Any]], rejected: list[dict[str, Any]], compute_s: float, draws: int
    ) -> ChunkResult:
        """The result of a chunk whose chips gave ``records`` (encoded here)."""
        in_spec = sum(1 for r in records if r["in_spec"])
        return cls(encode_records(records), len(records), in_spec, rejected, compute_s, draws)

    def records(self) -> list[dict[str, Any]]:
        """The chips' records decoded again (tests, small chunks)."""
        return [json.loads(line) for line in self.lines.splitlines()]


def run_chunk(task: ChunkTask, shipment: LibraryShipment | None = None) -> ChunkResult:
    """Make one chunk's chips, simulate them together, judge each one.

    Parameters
    ----------
    task
        The chunk.
    shipment
        The compiled loop sent by the client, installed in this worker's cache once
        (``None``: found in, or built into, the local cache).

    Returns
    -------
    ChunkResult
    """
    t0 = time.perf_counter()
    install_library(shipment)
    if isinstance(task.chips, Draws):
        configs, params, rejected = task.chips.make()
        indices = [p["index"] for p in params]
        params = [{k: v for k, v in p.items() if k != "index"} for p in params]
    else:
        indices = [i for i, _, _ in task.chips]
        configs = [sim_config_from_reader(ConfigReader(c, prefix=f"chip {i}")) for i, c, _ in task.chips]
        params, rejected = [p for _, _, p in task.chips], []
    records = []
    if configs:
        recipe = task.recipe
        result = simulate_batch(
            build_from_recipe(recipe),
            configs,
            program_from_dict(task.program),
            params=recipe.params,
            final_hold_s=task.final_hold_s,
            fan_policy=task.fan_policy,
            columns=FIGURE_COLUMNS,  # the figures' columns only: the loop writes a third of the log
        )
        min_times = {(a, b): t for a, b, t in task.min_times}
        for j, index in enumerate(indices):
            figures = chip_figures(result.log(j), result.status[j], task.spec, min_times, task.band_c)
            figures["trip"] = result.trip_reason[j]
            records.append({"index": index, **figures, "parameters": params[j]})
    result = ChunkResult.of(records, rejected, 0.0, len(configs) + len(rejected))
    return replace(result, compute_s=time.perf_counter() - t0)  # the encoding included
