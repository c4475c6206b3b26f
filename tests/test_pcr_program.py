"""PCR program format: shipped programs, flattening, touchdown, estimates, errors."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
import yaml

from thermo_casadi.errors import ConfigError
from thermo_casadi.pcr.program import load_program, program_from_dict, program_to_dict

PCR = Path(__file__).resolve().parents[1] / "configs" / "pcr"


def write(tmp_path: Path, data: dict) -> Path:
    p = tmp_path / "prog.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_standard_program_flattens_to_the_expected_sequence() -> None:
    prog = load_program(PCR / "standard_3step.yaml")
    flat = prog.flatten()
    assert len(flat) == 1 + 30 * 3 + 2
    assert [s.temperature_c for s in flat[1:4]] == [95, 55, 72]
    assert flat[4].cycle == 2 and flat[4].cycles == 30 and flat[4].label == "cycling 2/30: denature"
    assert flat[-1].final_hold and not flat[-2].final_hold
    # 120 + 30 * 45 + 60 s of holds, plus transitions at 30 C/s up, 20 C/s down, 1 s to settle each
    transitions = (95 - 25) / 30 + 1 + 30 * (40 / 20 + 17 / 30 + 23 / 30 + 3) - 23 / 30 - 1 + 22 / 20 + 1
    assert prog.estimate_duration_s(start_c=25) == pytest.approx(120 + 30 * 45 + 60 + transitions)


def test_all_shipped_programs_validate() -> None:
    names = sorted(p.name for p in PCR.glob("*.yaml"))
    assert {"standard_3step.yaml", "two_step.yaml", "touchdown.yaml", "paper_fig10.yaml"} <= set(names)
    for path in PCR.glob("*.yaml"):
        assert load_program(path).flatten()


def test_touchdown_lowers_the_anneal_then_stays() -> None:
    flat = load_program(PCR / "touchdown.yaml").flatten()
    anneal = [s.temperature_c for s in flat if s.name == "anneal"]
    assert anneal[:3] == [65.0, 64.5, 64.0]
    assert anneal[10] == 60.0 and anneal[-1] == 60.0 and len(anneal) == 30


def test_fig10_covers_all_six_transitions() -> None:
    temps = [s.temperature_c for s in load_program(PCR / "paper_fig10.yaml").flatten()]
    pairs = set(itertools.pairwise(temps))
    assert pairs == {(55, 95), (95, 55), (55, 72), (72, 95), (95, 72), (72, 55)}


def test_pause_holds_the_previous_temperature_and_round_trip() -> None:
    data = {
        "name": "p",
        "stages": [
            {
                "steps": [
                    {"name": "warm", "temperature_c": 60, "hold_s": 5},
                    {"name": "add enzyme", "pause": {"message": "add enzyme", "resume_after_s": 2}},
                    {"name": "go", "temperature_c": 95, "hold_s": 5, "ramp_c_per_s": 2},
                ]
            }
        ],
    }
    prog = program_from_dict(data)
    flat = prog.flatten()
    assert flat[1].pause is not None and flat[1].temperature_c == 60
    assert program_from_dict(program_to_dict(prog)).flatten() == flat
    # a ramp slower than the achievable rate sets the transition time
    assert prog.estimate_duration_s(settle_s=0) == pytest.approx(10 + 35 / 2)


@pytest.mark.parametrize(
    ("data", "pattern"),
    [
        (
            {"stages": [{"steps": [{"temperature_c": 130, "hold_s": 1}]}]},
            r"prog\.yaml: stages\[0\]\.steps\[0\]\.temperature_c = 130: "
            r"outside the chip's safe range 20\.\.100",
        ),
        (
            {"stages": [{"steps": [{"temperature_c": 95, "hold_s": -1}]}]},
            r"stages\[0\]\.steps\[0\]\.hold_s = -1: expected a finite number >= 0",
        ),
        (
            {"stages": [{"cycles": 0, "steps": [{"temperature_c": 95, "hold_s": 1}]}]},
            r"stages\[0\]\.cycles = 0: expected an integer >= 1",
        ),
        (
            {"stages": [{"steps": [{"temperature_c": 95, "hold": 1}]}]},
            r"stages\[0\]\.steps\[0\]\.hold: unknown key \(did you mean 'hold_s'\?\)",
        ),
        ({"stags": []}, r"prog\.yaml: stags: unknown key \(did you mean 'stages'\?\)"),
        ({"stages": []}, r"stages = \[\]: expected a non-empty list of stages"),
        (
            {"stages": [{"steps": [{"pause": "x", "temperature_c": 50}]}]},
            r"a pause step holds the current temperature",
        ),
        (
            {
                "stages": [
                    {
                        "cycles": 12,
                        "steps": [{"temperature_c": 25, "hold_s": 1, "touchdown": {"delta_c": -1}}],
                    }
                ]
            },
            r"touchdown takes 'step 1' to 19 C in cycle 7, outside the safe range",
        ),
    ],
)
def test_bad_programs_name_file_key_and_value(tmp_path: Path, data: dict, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        load_program(write(tmp_path, data))
