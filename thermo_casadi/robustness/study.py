"""A robustness study: a controller, a program, a batch of chips -> the output folder.

:func:`run_study` draws nothing itself (see :mod:`.spread`); it computes the
minimum times on the controller's model once, cuts the batch into chunks,
runs them (:mod:`.execute`), keeps ``robustness.json`` on disk after every
chunk (``"complete": false`` until the end, so an interrupted run leaves
what it did), then writes ``summary.txt``, ``robustness.png`` and the worst
chip as ``worst_plant.yaml`` (replay it with ``thermo-casadi run --plant``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from .. import __version__
from ..board.simconfig import SimConfig, plant_file_dict
from ..optimal.limits import minimum_times
from ..pcr.program import Program, program_to_dict
from ..progress import Progress
from ..serialize import write_json
from .controller import ControllerRecipe, load_law_model
from .evaluate import Spec, program_pairs
from .execute import ChunkPlanner, ChunkResult, ChunkTask, Execution, open_runner, plan_execution
from .report import JSON_NAME, write_report
from .spread import Batch, Draws
from .stream import SAMPLES_NAME, SampleWriter

#: Rounds of new draws for rejected ones before a study stops short of the chips asked for.
MAX_TOP_UPS = 20
#: ``(round, first index, draws)`` -> more draws of the same batch (:func:`~.spread.draws_from_spread`).
TopUp = Callable[[int, int, int], Draws]


@dataclass(frozen=True)
class StudySettings:
    """How a study runs.

    Attributes
    ----------
    spec
        What a chip must meet.
    final_hold_s
        Length of a final ``hold_s: 0`` step.
    fan_policy
        The loop's fan policy.
    band_c
        Settling band in C.
    scheduler
        A Dask scheduler address (default ``$DASK_SCHEDULER_ADDRESS``, else a LocalCluster).
    workers
        LocalCluster worker processes (default: one per core; 1 runs here, without Dask).
    chunk_size
        Chips per chunk (default: chosen so a chunk takes ~1 s, from the measured cost per chip).
    plots
        Write ``robustness.png``.
    """

    spec: Spec = field(default_factory=Spec)
    final_hold_s: float = 10.0
    fan_policy: str = "always_on"
    band_c: float = 0.5
    scheduler: str | None = None
    workers: int | None = None
    chunk_size: int | None = None
    plots: bool = True


def study_payload(
    recipe: ControllerRecipe,
    program: Program,
    source: dict[str, Any],
    settings: StudySettings,
    requested: int,
    seed: int,
    min_times: dict[tuple[float, float], float],
    counts: tuple[int, int],
    rejected: Sequence[dict[str, Any]],
    execution: Execution,
    complete: bool,
) -> dict[str, Any]:
    """The ``robustness.json`` content; the chips' records are in ``samples.jsonl`` beside it.

    Parameters
    ----------
    recipe, program, settings
        What ran.
    source
        How the batch was made.
    requested, seed
        Chips asked for, and the seed.
    min_times
        The minimum times used.
    counts
        ``(chips run, chips in spec)`` so far.
    rejected
        The draws not run.
    execution
        Where it ran.
    complete
        Whether every chunk is in.

    Returns
    -------
    dict
    """
    done, in_spec = counts
    return {
        "software": {"name": "thermo_casadi", "version": __version__},
        "complete": complete,
        "controller": asdict(recipe),
        "program": program_to_dict(program),
        "spec": asdict(settings.spec),
        "band_c": settings.band_c,
        "final_hold_s": settings.final_hold_s,
        "fan_policy": settings.fan_policy,
        "source": source,
        "seed": seed,
        "samples_requested": requested,
        "samples_run": done,
        "samples_file": SAMPLES_NAME,
        "rejected": list(rejected),
        "in_spec": in_spec,
        "fraction_in_spec": in_spec / done if done else None,
        "min_times": [{"from_c": a, "to_c": b, "min_time_s": t} for (a, b), t in sorted(min_times.items())],
        "execution": execution.to_dict(),
    }


class _Chips:
    """The chips of a study as ranges of draws: a :class:`Batch` (made already) or :class:`Draws` rounds."""

    def __init__(self, batch: Batch | Draws) -> None:
        self.batch = batch if isinstance(batch, Batch) else None
        self.rounds: list[Draws] = [] if isinstance(batch, Batch) else [batch]
        self.rejected: list[dict[str, Any]] = list(batch.rejected) if isinstance(batch, Batch) else []
        self.source = batch.source

    def size(self, round_: int) -> int:
        assert self.batch is None or round_ == 0
        return len(self.batch.chips) if self.batch is not None else self.rounds[round_].size

    def part(self, round_: int, i0: int, i1: int) -> Any:
        if self.batch is None:
            return self.rounds[round_].part(i0, i1)
        b = self.batch
        return tuple(
            (p["index"], plant_file_dict(c), {k: v for k, v in p.items() if k != "index"})
            for p, c in zip(b.parameters[i0:i1], b.chips[i0:i1], strict=True)
        )

    def chip_of(self, index: int) -> SimConfig:
        """Chip ``index`` made again (the worst chips, for their plant file and traces)."""
        if self.batch is not None:
            return next(
                c for p, c in zip(self.batch.parameters, self.batch.chips, strict=True) if p["index"] == index
            )
        draws = next(d for d in self.rounds if d.start <= index < d.start + d.size)
        row = index - draws.start
        chips, _, _ = draws.part(row, row + 1).make()
        return chips[0]


def run_study(
    recipe: ControllerRecipe,
    program: Program,
    batch: Batch | Draws,
    out_dir: str | Path,
    settings: StudySettings | None = None,
    *,
    requested: int | None = None,
    seed: int = 0,
    nominal: SimConfig | None = None,
    log: Callable[[str], None] = print,
    execution: Execution | None = None,
    top_up: TopUp | None = None,
) -> dict[str, Any]:
    """Run the batch and write the output folder; returns the ``robustness.json`` content.

    Parameters
    ----------
    recipe
        The controller.
    program
        The PCR program.
    batch
        The chips: a :class:`Batch` made in memory, or :class:`Draws` made into chips chunk by chunk
        where they run (what the command uses; memory flat with the chip count).
    out_dir
        Output folder (created).
    settings
        How to run (spec, Dask, chunks).
    requested
        Chips asked for (default: the draws).
    seed
        The seed the batch was drawn with (recorded).
    nominal
        The nominal chip, drawn against the worst runs in the plot.
    log
        Where progress lines go.
    execution
        Force where to run (default: from ``settings.scheduler`` / ``workers``;
        the benchmark runs a one-worker LocalCluster this way).
    top_up
        ``(round, first index, n)`` -> ``n`` more draws, run in place of rejected ones until
        ``requested`` chips ran (at most :data:`MAX_TOP_UPS` rounds); ``None``: no replacements.
    """
    settings = settings or StudySettings()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    chips = _Chips(batch)
    draws0 = chips.size(0) + (len(chips.rejected) if chips.batch is not None else 0)
    requested = requested if requested is not None else draws0
    model = load_law_model(recipe)
    targets = [s.temperature_c for s in program.flatten() if s.pause is None]
    pairs = [p for p in program_pairs(targets) if abs(p[1] - p[0]) > settings.band_c]
    min_times: dict[tuple[float, float], float] = {}

    def find_min_times() -> dict[tuple[float, float], float]:
        # CasADi work of the client: overlaps the cluster's start (open_runner's prepare)
        times = minimum_times(model, pairs, v_max_v=recipe.v_max_v, band_c=settings.band_c, dt_s=model.dt_s)
        min_times.update(times)
        return times

    execution = execution or plan_execution(settings.scheduler, settings.workers)
    if execution.note:
        log(f"robustness: running in a single process ({execution.note})")
    path = out / JSON_NAME
    writer = SampleWriter(out / SAMPLES_NAME)
    program_dict = program_to_dict(program)

    def save(complete: bool) -> dict[str, Any]:
        payload = study_payload(
            recipe,
            program,
            chips.source,
            settings,
            requested,
            seed,
            min_times,
            (writer.count, writer.in_spec),
            chips.rejected,
            execution,
            complete,
        )
        write_json(path, payload)
        return payload

    progress: Progress | None = None

    def on_chunk(result: ChunkResult) -> None:
        writer.write_lines(result.lines, result.chips, result.in_spec)
        chips.rejected.extend(result.rejected)
        save(False)
        if progress is not None and writer.count:
            ok = writer.in_spec
            progress.update(writer.count, f"{ok} in spec ({100.0 * ok / writer.count:.1f} %)")

    where = execution.scheduler or (
        f"LocalCluster, {execution.workers} workers" if execution.mode == "dask" else ""
    )
    chunking = f"chunks of {settings.chunk_size}" if settings.chunk_size else "chunks of ~1 s"
    log(
        f"robustness: {requested} chips x {program.name}, {chunking}, "
        f"{execution.mode}{' (' + where + ')' if where else ''}"
    )
    progress = Progress("robustness", requested, "chips")
    try:
        with open_runner(execution, recipe, find_min_times) as runner:
            times = tuple((a, b, t) for (a, b), t in sorted(runner.prepared.items()))
            planner = ChunkPlanner(0, max(1, execution.workers), settings.chunk_size)
            round_ = 0
            while True:
                planner.restart(chips.size(round_))

                def make_task(i0: int, i1: int, r: int = round_) -> ChunkTask:
                    return ChunkTask(
                        recipe,
                        program_dict,
                        chips.part(r, i0, i1),
                        settings.spec,
                        times,
                        settings.final_hold_s,
                        settings.fan_policy,
                        settings.band_c,
                    )

                runner.run(planner, make_task, on_chunk)
                missing = requested - writer.count
                if top_up is None or chips.batch is not None or missing <= 0 or round_ >= MAX_TOP_UPS:
                    break
                last = chips.rounds[-1]
                round_ += 1
                chips.rounds.append(top_up(round_, last.start + last.size, missing))
    except KeyboardInterrupt:
        progress.close()
        writer.finish()
        save(False)
        log(f"robustness: interrupted; {writer.count} chips kept in {out / SAMPLES_NAME} (complete: false)")
        raise
    except BaseException:
        writer.finish()  # what ran is kept; robustness.json says complete: false
        raise
    finally:
        progress.close()
    writer.finish()
    if writer.count < requested and top_up is not None and chips.batch is None:
        log(f"robustness: {writer.count} of {requested} chips after {MAX_TOP_UPS} rounds of new draws")
    payload = save(True)
    write_report(out, payload, recipe, program, chips.chip_of, settings, nominal, log)
    return payload
