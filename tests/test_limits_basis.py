"""A run's minimum time counts the loop's one-sample delay and the controller's preview (issue 13)."""

from __future__ import annotations

import numpy as np
import pytest

from thermo_casadi.model import paper_model
from thermo_casadi.optimal.actual import minimum_time_from
from thermo_casadi.pcr.limits_basis import model_basis
from thermo_casadi.pcr.runner import first_action_sample, transition_limit_s

DT = 0.055


def test_a_controller_without_preview_is_measured_against_what_it_can_do() -> None:
    basis = model_basis(paper_model(4), 3.5, DT, preview=0)
    plant = basis.plants[True]
    x55 = plant.steady_state(55.0)
    k = 10  # the set point changes 55 -> 72 C here; the heater still holds 55 C over this sample
    states = np.tile(x55, (k + 300, 1))
    limit = transition_limit_s(basis, states, k, True, 55.0, 72.0, 0.5, len(states))
    # physics with the loop's delay: the heater answers from sample k + 1 at the earliest; at full
    # power from there, the first sample at or above 71.5 C is a lower bound of any settling
    q_top = float(plant.q_bound(np.array([55.0]))[0][0])
    x, samples = x55.copy(), 1
    while float(plant.C @ x) + plant.ambient_c < 71.5:
        x = plant.Ad @ x + plant.Bd * q_top
        samples += 1
    assert limit >= samples * DT - 1e-12
    # the heater acting on the change sample itself (the old definition) is one sample less: a
    # "minimum" no controller without preview can reach in this loop
    old = minimum_time_from(plant, x55, 55.0, 72.0).time_s
    assert old == pytest.approx(limit - DT) and old < samples * DT
    assert first_action_sample(basis, k, len(states)) == k + 1


def test_the_mpc_preview_moves_the_first_action_before_the_change() -> None:
    # at sample j the MPC sees the targets up to j + 51; its command acts from j + 1
    basis = model_basis(paper_model(4), 3.5, DT, preview=51)
    plant = basis.plants[True]
    states = np.tile(plant.steady_state(55.0), (400, 1))
    assert basis.lead_samples == 50 and first_action_sample(basis, 60, 400) == 10
    with_preview = transition_limit_s(basis, states, 60, True, 55.0, 72.0, 0.5, 400)
    without = transition_limit_s(model_basis(paper_model(4), 3.5, DT), states, 60, True, 55.0, 72.0, 0.5, 400)
    assert with_preview < without  # starting early (within the hold band) is worth samples
