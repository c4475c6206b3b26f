"""Control through an input dead time: the model-following law and the MPC predict through it."""

from __future__ import annotations

import numpy as np

from thermo_casadi.control.closedloop import simulate_closed_loop
from thermo_casadi.control.law import model_following_pi
from thermo_casadi.model import HammersteinModel, Structure
from thermo_casadi.mpc.controller import MpcController
from thermo_casadi.mpc.settings import MpcSettings

#: A hot-air rig with a 3-sample transport delay (heater input 0..100, 0.4 C per unit).
RIG = HammersteinModel(
    Structure(n=2, m=1, input="v", zero=False, delay=3),
    {"a1": 0.25, "a2": 0.01, "b2": 0.004},
    ambient_c=22.0,
    dt_s=1.0,
)
BLIND = RIG.replace(structure=RIG.structure.with_delay(0))  # the same model, blind to the delay
GAINS = {"kc": 1.0, "ti_s": 15.0}


def overshoot(y: np.ndarray, target: float) -> float:
    return float(np.max(y) - target)


def test_model_following_law_predicts_through_the_dead_time() -> None:
    r = np.r_[np.full(10, 40.0), np.full(190, 50.0)]
    smith = model_following_pi(RIG, GAINS, 100.0, reference_tau_s=5.0)
    blind = model_following_pi(BLIND, GAINS, 100.0, reference_tau_s=5.0)
    assert smith.state_names[-3:] == ("q_pending", "q_pending2", "q_pending3")
    y_smith = simulate_closed_loop(RIG, smith, r, initial_temperature_c=40.0).temperature_c
    y_blind = simulate_closed_loop(RIG, blind, r, initial_temperature_c=40.0).temperature_c
    # an exact model with its delay: the output follows the reference and settles on the set point
    assert overshoot(y_smith, 50.0) < 0.05
    assert abs(y_smith[-1] - 50.0) < 0.01
    assert overshoot(y_blind, 50.0) > 5 * max(overshoot(y_smith, 50.0), 0.01)


def test_a_chip_model_keeps_its_state_layout() -> None:
    chip = BLIND
    ctl = model_following_pi(chip, GAINS, 100.0, delay_samples=1)
    assert ctl.state_names[-1] == "q_pending" and "q_pending2" not in ctl.state_names


def run_mpc(controller: MpcController, plant: HammersteinModel, r: np.ndarray) -> np.ndarray:
    """The board loop's timing: the command computed at k acts from k+1, then the plant's dead time."""
    Ad, Bd = plant.discretise()
    q_rest = float((r[0] - plant.ambient_c) / plant.dc_gain())
    x = plant.steady_state(q_rest)  # input v: q = v
    queue = [q_rest] * plant.structure.delay + [0.0]
    controller.reset(plant.ambient_c + x[-1], r[0])
    y = np.empty(r.size)
    for k in range(r.size):
        y[k] = plant.ambient_c + x[-1]
        out = controller.step(float(r[k]), float(y[k]))
        x = Ad @ x + Bd.ravel() * queue[0]
        queue = [*queue[1:], out.q]
    return y


def test_mpc_plans_through_the_dead_time() -> None:
    r = np.r_[np.full(10, 40.0), np.full(120, 50.0)]
    settings = MpcSettings(v_max_v=100.0, horizon=40, noise_c=0.05)
    y_smith = run_mpc(MpcController(RIG, settings), RIG, r)
    y_blind = run_mpc(MpcController(BLIND, settings), RIG, r)
    assert abs(y_smith[-1] - 50.0) < 0.05
    assert overshoot(y_smith, 50.0) < 0.2
    assert overshoot(y_blind, 50.0) > overshoot(y_smith, 50.0) + 0.3


def test_model_plant_board_and_synthetic_records_delay_the_heat() -> None:
    from thermo_casadi.identify.synthetic import ClosedLoopSettings, closed_loop_dataset
    from thermo_casadi.pcr.evaluate import ModelPlantBoard

    board = ModelPlantBoard(RIG, v_max_v=100.0)
    temps = [board.exchange(80.0).temperature_c for _ in range(6)]
    # the first command reaches the linear part after 3 samples, its output one sample later
    assert temps[:4] == [RIG.ambient_c] * 4 and temps[5] > temps[4] > RIG.ambient_c
    d = closed_loop_dataset(
        ClosedLoopSettings(duration_s=80.0, noise_std_c=0.0, v_max_v=3.5, v_full_scale=5.0), RIG
    )
    sim = RIG.simulate(d.voltage_v, x0="zero").temperature_c
    assert abs(d.temperature_c - sim).max() < 0.01  # ADC quantisation only
