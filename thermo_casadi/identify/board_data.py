"""Identification data from the simulated DAQ board: the ``experiment`` command, in-process.

A job's dataset entry ``{experiment: {config: ..., plant: ...}}`` runs an
experiment file (``configs/experiments/``) on the simulated board -- the
real frame protocol over a pseudo-terminal, the board's DAC/ADC chain, the
plant file's physics -- exactly as ``thermo-casadi experiment CONFIG --plant
PLANT`` does, and hands the record to the fit as a
:class:`~thermo_casadi.dataset.Dataset`.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from .. import __version__
from ..board.driver import open_board
from ..board.simconfig import SimConfig, load_sim_config
from ..dataset import Dataset
from ..errors import IdentificationError
from ..experiment.config import ExperimentConfig, load_experiment
from ..experiment.runner import run_experiment


def experiment_dataset(
    config: str | Path | ExperimentConfig,
    plant: str | Path | SimConfig | None = None,
    *,
    noise_std_c: float | None = None,
    seed: int | None = None,
    name: str | None = None,
) -> Dataset:
    """Run an experiment file on the simulated board and return its record.

    Parameters
    ----------
    config
        Experiment YAML (step / PRBS / multi-level / PI), or one already loaded.
    plant
        Plant file or :class:`SimConfig` for the simulated board (default: paper model 4).
    noise_std_c, seed
        Optional overrides of the plant file's sensor noise and random seed
        (e.g. a different noise realisation for a validation record).
    name
        Label of the dataset (default: the experiment's name).

    Returns
    -------
    Dataset
        Columns as the ``experiment`` command writes them; the metadata
        records the experiment, the plant and the stop reason.

    Raises
    ------
    IdentificationError
        If the run did not complete (a safety stop or a board error).
    """
    exp = config if isinstance(config, ExperimentConfig) else load_experiment(config)
    sim = plant if isinstance(plant, SimConfig) else load_sim_config(plant)
    if noise_std_c is not None:
        sim = replace(sim, noise_std_c=float(noise_std_c))
    if seed is not None:
        sim = replace(sim, seed=int(seed))
    with open_board("sim", plant=sim) as board:
        result = run_experiment(board, exp)
    if result.stop_reason != "completed" or result.error is not None:
        raise IdentificationError(
            f"experiment {exp.name} on the simulated board ({sim.name}) stopped: {result.stop_reason}"
            f"{f' ({result.error})' if result.error else ''} after {result.samples} samples"
        )
    c = result.columns
    extra = {k: v for k, v in c.items() if k not in ("t_s", "voltage_v", "temperature_c")}
    meta = {
        "kind": "experiment",
        "name": name or f"{exp.name}.csv",
        "software": f"thermo_casadi {__version__}",
        "dt_s": result.dt_s,
        "clock": result.clock,
        "mode": exp.mode,
        "stop_reason": result.stop_reason,
        "experiment": exp.to_dict(),
        "plant": sim.to_dict(),
        "source": "simulated board via thermo_casadi.identify.board_data (= thermo-casadi experiment)",
    }
    return Dataset(c["t_s"], c["voltage_v"], c["temperature_c"], columns=extra, meta=meta)
