"""Shared builders for the identification tests: known models and rich inputs."""

from __future__ import annotations

import numpy as np

from thermo_casadi.dataset import Dataset
from thermo_casadi.model import HammersteinModel, Structure, paper_model

#: n = 3: poles -0.2, -1, -4; zeros -0.5, -2; DC gain 8 per unit q.
MODEL_N3 = HammersteinModel(
    Structure(n=3, m=1, input="v2"),
    {"a1": 5.2, "a2": 5.0, "a3": 0.8, "b1": 6.4, "b2": 16.0, "b3": 6.4},
    ambient_c=24.0,
)


def random_steps(
    n: int, seed: int, low: float = 0.5, high: float = 3.5, hold: tuple = (20, 80)
) -> np.ndarray:
    """Piecewise-constant voltages with random levels and hold times."""
    rng = np.random.default_rng(seed)
    v = np.empty(n)
    k = 0
    while k < n:
        h = int(rng.integers(*hold))
        v[k : k + h] = rng.uniform(low, high)
        k += h
    return v


def simulated_dataset(
    model: HammersteinModel,
    n: int = 3000,
    seed: int = 0,
    noise_c: float = 0.0,
    x0: str | np.ndarray = "steady",
    noise_seed: int | None = None,
) -> Dataset:
    """The model's simulated response to random steps, plus optional white noise."""
    v = random_steps(n, seed)
    sim = model.simulate(v, x0=x0)
    y = sim.temperature_c
    if noise_c:
        rng = np.random.default_rng(seed + 1000 if noise_seed is None else noise_seed)
        y = y + noise_c * rng.standard_normal(n)
    return Dataset(sim.t_s, v, y)


def model4() -> HammersteinModel:
    """Paper model 4 (the default plant)."""
    return paper_model(4)
