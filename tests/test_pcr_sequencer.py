"""The PCR sequencer: hold-start rule, ramps, pauses, final hold, live edits."""

from __future__ import annotations

import itertools

import pytest

from thermo_casadi.pcr.program import program_from_dict
from thermo_casadi.pcr.sequencer import ProgramSequencer

DT = 0.1


def program(*steps: dict, cycles: int = 1):
    return program_from_dict({"stages": [{"cycles": cycles, "steps": list(steps)}]})


def drive(seq: ProgramSequencer, temperature, n: int, k0: int = 0):
    """Call update n times with temperature(t, setpoint) as the 'plant'; return commands."""
    out, sp = [], None
    for k in range(k0, k0 + n):
        t = k * DT
        cmd = seq.update(t, temperature(t, sp))
        out.append(cmd)
        if cmd is None:
            break
        sp = cmd.setpoint_c
    return out


def test_hold_timer_starts_inside_the_band_not_at_the_set_point_change() -> None:
    events = []
    seq = ProgramSequencer(
        program({"temperature_c": 60, "hold_s": 1.0}, {"temperature_c": 70, "hold_s": 1}),
        on_event=lambda kind, t, **f: events.append((kind, round(t, 6))),
    )
    # the chip reaches 59.5 C (inside +-0.5) only at t = 2.0 s
    cmds = drive(seq, lambda t, sp: 40 + 9.75 * t if t < 2.0 else 60.0, 60)
    holds = [e for e in events if e[0] == "hold_start"]
    assert holds[0] == ("hold_start", 2.0)
    step_of = [c.step for c in cmds if c is not None]
    assert step_of.index(1) == 30  # 1 s hold after 2.0 s: the next step starts at t = 3.0 s


def test_overshoot_outside_the_band_does_not_start_the_hold() -> None:
    seq = ProgramSequencer(program({"temperature_c": 60, "hold_s": 0.5}, {"temperature_c": 61, "hold_s": 5}))
    temps = {0: 50.0, 1: 61.5, 2: 60.8, 3: 60.4}  # overshoot at 61.5 and 60.8: outside the band

    cmds = drive(seq, lambda t, sp: temps.get(round(t / DT), 60.0), 12)
    # hold starts at k = 3 (60.4 C); 0.5 s later (k = 8) the next step begins
    assert [c.step for c in cmds[:8]] == [0] * 8 and cmds[8].step == 1


def test_ramp_moves_the_set_point_at_the_given_rate() -> None:
    seq = ProgramSequencer(
        program({"temperature_c": 50, "hold_s": 0}, {"temperature_c": 60, "hold_s": 1, "ramp_c_per_s": 2.0})
    )
    cmds = drive(seq, lambda t, sp: sp if sp is not None else 50.0, 80)
    ramp = [c.setpoint_c for c in cmds if c is not None and c.step == 1]
    steps = [b - a for a, b in itertools.pairwise(ramp) if b > a]
    assert steps and max(steps) == pytest.approx(2.0 * DT)
    assert ramp[-1] == 60.0
    assert len([s for s in ramp if s < 60.0]) == pytest.approx(10 / (2.0 * DT), abs=2)


def test_pause_holds_until_resumed_and_final_hold_limit() -> None:
    seq = ProgramSequencer(
        program(
            {"temperature_c": 60, "hold_s": 0.2},
            {"name": "add", "pause": "add enzyme"},
            {"temperature_c": 70, "hold_s": 0},
        ),
        final_hold_s=0.5,
    )
    cmds = drive(seq, lambda t, sp: 60.0, 30)
    assert all(c is not None and c.setpoint_c == 60 for c in cmds)  # waiting in the pause
    seq.resume()
    more = drive(seq, lambda t, sp: 70.0, 30, k0=30)
    assert more[0].setpoint_c == 70 and more[-1] is None and seq.finished
    assert len([c for c in more if c is not None]) == pytest.approx(0.5 / DT + 1, abs=1)


def test_jump_and_edit_future_steps_while_running() -> None:
    prog = program(
        {"temperature_c": 60, "hold_s": 100},
        {"temperature_c": 70, "hold_s": 100},
        {"temperature_c": 80, "hold_s": 100},
    )
    seq = ProgramSequencer(prog)
    assert seq.update(0.0, 60).target_c == 60
    seq.jump_to(2)
    assert seq.update(0.1, 60).target_c == 80
    new = program({"temperature_c": 90, "hold_s": 1}).flatten()
    seq.set_steps(new)
    assert [s.temperature_c for s in seq.steps] == [60, 70, 80, 90] and seq.steps[-1].index == 3
    with pytest.raises(IndexError, match="step 9 does not exist"):
        seq.jump_to(9)


def test_preview_shows_the_coming_steps() -> None:
    seq = ProgramSequencer(
        program(
            {"temperature_c": 60, "hold_s": 1.0},
            {"temperature_c": 70, "hold_s": 0.5},
            {"temperature_c": 80, "hold_s": 0},
        ),
        final_hold_s=None,
    )
    # hold not started: assume it starts now -> 10 samples of 60, 5 of 70, then 80 for ever
    assert seq.update(0.0, 50.0).target_c == 60
    assert seq.preview(20, DT) == [60.0] * 10 + [70.0] * 5 + [80.0] * 5
    # 0.3 s into the hold: 7 samples of 60 are left
    seq.update(0.1, 60.0)
    seq.update(0.4, 60.0)
    assert seq.preview(10, DT) == [60.0] * 7 + [70.0] * 3


def test_freeze_stops_the_hold_timer_until_resumed() -> None:
    seq = ProgramSequencer(program({"temperature_c": 60, "hold_s": 1.0}, {"temperature_c": 70, "hold_s": 1}))
    cmds = drive(seq, lambda t, sp: 60.0, 5)  # hold started at t = 0, 0.4 s done
    seq.freeze()
    frozen = drive(seq, lambda t, sp: 60.0, 50, k0=5)  # 5 s frozen: still step 0
    assert all(c.step == 0 for c in cmds + frozen) and seq.frozen
    seq.resume()
    after = drive(seq, lambda t, sp: 60.0, 10, k0=55)
    # 0.4 s of the hold ran before the freeze and 0.1 s from the last frozen sample on: 0.5 s to go
    assert [c.step for c in after].index(1) == 5


def test_steps_added_after_a_final_hold_are_run() -> None:
    seq = ProgramSequencer(program({"temperature_c": 60, "hold_s": 0}), final_hold_s=None)
    drive(seq, lambda t, sp: 60.0, 10)
    assert seq.steps[0].final_hold
    seq.set_steps(program({"temperature_c": 70, "hold_s": 1}).flatten())
    assert seq.update(1.0, 60.0).target_c == 70  # the endless hold gave way to the new step


def test_preview_counts_a_hold_that_is_not_a_multiple_of_dt_as_the_sequencer_runs_it() -> None:
    dt = 0.055
    seq = ProgramSequencer(program({"temperature_c": 60, "hold_s": 6.0}, {"temperature_c": 70, "hold_s": 1}))
    seq.update(0.0, 60.0)  # the hold starts at t = 0
    preview = seq.preview(120, dt)
    steps = []
    for k in range(120):
        steps.append(seq.update(k * dt, 60.0).target_c)
    assert preview.index(70.0) == steps.index(70.0) == 110  # ceil(6 / 0.055)
