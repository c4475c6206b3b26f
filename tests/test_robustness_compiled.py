"""The compiled batch loop gives the numpy batch's logs, and is built once into the per-user cache."""

from __future__ import annotations

import random
import stat
from pathlib import Path

import numpy as np
import pytest

from thermo_casadi.board.simconfig import default_sim_config, load_sim_config
from thermo_casadi.cache import CacheError, digest_path
from thermo_casadi.errors import ConfigError
from thermo_casadi.pcr.program import load_program, program_from_dict
from thermo_casadi.robustness import compiled
from thermo_casadi.robustness.batch import simulate_batch
from thermo_casadi.robustness.controller import build_from_recipe, resolve_controller
from thermo_casadi.robustness.spread import batch_from_spread, load_spread
from thermo_casadi.runtime.safety import SafetyLimits

CONFIGS = Path(__file__).resolve().parents[1] / "configs"

#: Every transition kind in a few seconds: heating, cooling, a ramp, a zero hold, a pause.
SHORT = program_from_dict(
    {
        "stages": [
            {"steps": [{"temperature_c": 60, "hold_s": 1.0}, {"temperature_c": 90, "hold_s": 1.0}]},
            {
                "cycles": 2,
                "steps": [
                    {"temperature_c": 70, "hold_s": 0.5, "ramp_c_per_s": 15},
                    {"temperature_c": 72, "hold_s": 0},
                ],
            },
            {"steps": [{"name": "add", "pause": {"message": "add"}}, {"temperature_c": 55, "hold_s": 0}]},
        ]
    }
)
#: Columns that are codes or exact decisions: identical in both paths.
EXACT = ("t_s", "setpoint_c", "target_c", "adc_code", "dac_code", "voltage_v", "fan", "step")


def _chips(n: int, seed: int):
    """Chips of the issue's batch, plus a different film, a quiet chip and a weak supply."""
    chips = list(batch_from_spread(load_spread(CONFIGS / "robustness" / "paper_batch.yaml"), n, seed).chips)
    chips[0] = chips[0].replace(sensor=chips[0].sensor.replace(r0_ohm=101.5, a_per_c=3.95e-3))
    chips[1] = chips[1].replace(noise_std_c=0.0)
    chips[2] = chips[2].replace(v_max_v=chips[2].v_max_v * 0.97)
    return chips


def _assert_same(a, b):
    assert a.rows.tolist() == b.rows.tolist()
    assert a.status == b.status
    assert a.trip_reason == b.trip_reason and a.trip_detail == b.trip_detail
    for name in a.columns:
        x, y = a.columns[name], b.columns[name]
        assert x.shape == y.shape, name
        assert np.array_equal(np.isnan(x), np.isnan(y)), name
        if name in EXACT:
            np.testing.assert_array_equal(x, y, err_msg=name)
        else:  # the law's C from two code generators: the same expressions, a tolerance all the same
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-9, err_msg=name)


@pytest.mark.parametrize(
    ("name", "program", "fan"),
    [
        ("default", SHORT, "always_on"),
        ("paper", SHORT, "cooling"),
        ("linear_pi", SHORT, "off"),
        ("default", load_program(CONFIGS / "pcr" / "paper_fig10.yaml"), "always_on"),
    ],
    ids=["default-short", "paper-short-cooling", "linear_pi-short", "default-fig10"],
)
def test_compiled_loop_equals_numpy_batch(name, program, fan):
    law = build_from_recipe(resolve_controller(name))
    chips = _chips(8, seed=3)
    kwargs = {"final_hold_s": 1.0, "fan_policy": fan}
    fast = simulate_batch(law, chips, program, engine="compiled", **kwargs)
    slow = simulate_batch(law, chips, program, engine="numpy", **kwargs)
    _assert_same(fast, slow)
    assert (fast.rows > 50).all()  # the chips ran the program, not just a sample or two


def test_compiled_loop_trips_as_the_numpy_batch():
    """Interlocks: the host's over-temperature limit trips some chips, at the same sample, same words."""
    law = build_from_recipe(resolve_controller("default"))
    chips = _chips(6, seed=5)
    limits = SafetyLimits(max_temperature_c=89.9)
    fast = simulate_batch(law, chips, SHORT, safety=limits, engine="compiled")
    slow = simulate_batch(law, chips, SHORT, safety=limits, engine="numpy")
    _assert_same(fast, slow)
    assert "over_temperature" in fast.trip_reason


def test_compiled_loop_draws_noise_for_the_running_chips_as_the_numpy_batch():
    """Chips stopped early draw no more noise: the others still get each its own stream."""
    law = build_from_recipe(resolve_controller("default"))
    chips = _chips(8, seed=5)
    limits = SafetyLimits(max_temperature_c=89.9)
    fast = simulate_batch(law, chips, SHORT, safety=limits, engine="compiled")
    _assert_same(fast, simulate_batch(law, chips, SHORT, safety=limits, engine="numpy"))
    assert len(set(fast.rows.tolist())) > 1  # chips stopped at different samples


def test_compiled_loop_gains_are_run_time_data(tmp_path, monkeypatch):
    """New gains (``--tune``'s grid) reuse the library: one build in the per-user cache, mode 0700."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    law = build_from_recipe(resolve_controller("default"))
    chips = _chips(3, seed=1)
    first = compiled.batch_library(law)
    stamp = first.stat().st_mtime_ns
    p = np.array(law.params, dtype=float)
    p[0] *= 2.0  # kc x 2
    tuned = simulate_batch(law, chips, SHORT, params=p, engine="compiled")
    _assert_same(tuned, simulate_batch(law, chips, SHORT, params=p, engine="numpy"))
    assert compiled.batch_library(law) == first and first.stat().st_mtime_ns == stamp
    assert first.parent == tmp_path / "thermo_casadi" / "batch"
    assert stat.S_IMODE(first.parent.stat().st_mode) == 0o700
    assert digest_path(first).is_file()


def test_compiled_library_changed_after_build_is_not_loaded(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    law = build_from_recipe(resolve_controller("default"))
    library = compiled.batch_library(law)
    monkeypatch.setattr(compiled, "_LOADED", {})
    with library.open("ab") as fh:
        fh.write(b"planted")
    with pytest.raises(CacheError, match="SHA-256"):
        compiled.load_library(library)
    rebuilt = compiled.batch_library(law)  # a library that does not match its digest is built again
    compiled.load_library(rebuilt)


def test_without_a_compiler_the_numpy_batch_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))  # nothing cached: it would have to build
    monkeypatch.setattr(compiled.shutil, "which", lambda _name: None)
    law = build_from_recipe(resolve_controller("default"))
    chips = _chips(3, seed=2)
    with pytest.warns(RuntimeWarning, match="no C compiler.*numpy loop"):
        result = simulate_batch(law, chips, SHORT)
    _assert_same(result, simulate_batch(law, chips, SHORT, engine="numpy"))
    with pytest.raises(compiled.BatchBuildError, match="no C compiler"):
        simulate_batch(law, chips, SHORT, engine="compiled")


@pytest.mark.parametrize("fan", ["cooling", "always_on"])
def test_compiled_loop_equals_numpy_batch_on_network_chips(fan):
    """Thermal-network chips (RK4, the fan changes the plant, their own films) on both engines."""
    base = load_sim_config(CONFIGS / "plants" / "chip_network.yaml")
    net = base.network
    chips = [
        base.replace(seed=5, network=net.__class__(**{**vars(net), "C1_j_per_k": net.C1_j_per_k * 1.08})),
        base.replace(seed=6, network=net.__class__(**{**vars(net), "R0_ohm": 101.0, "fan_factor": 1.6})),
        base.replace(seed=7, noise_std_c=0.0),
    ]
    law = build_from_recipe(resolve_controller("default"))
    kwargs = {"final_hold_s": 0.5, "fan_policy": fan}
    fast = simulate_batch(law, chips, SHORT, engine="compiled", **kwargs)
    _assert_same(fast, simulate_batch(law, chips, SHORT, engine="numpy", **kwargs))
    assert (fast.rows > 50).all()
    if fan == "cooling":
        assert 0 < np.nanmean(fast.columns["fan"]) < 1  # the fan really switched


def test_an_unknown_engine_is_refused():
    law = build_from_recipe(resolve_controller("default"))
    with pytest.raises(ConfigError, match="engine = 'fast': expected one of auto, compiled, numpy"):
        simulate_batch(law, [default_sim_config()], SHORT, engine="fast")


def test_batch_squarings_are_each_models_own():
    """The batch's exact ZOH uses the squarings each chip's own ``discretise`` would (one mapped call)."""
    from thermo_casadi.model.discretize import augmented_norm, squarings_for
    from thermo_casadi.robustness.plants import HammersteinBatch, _squarings_all

    base = default_sim_config().model
    # time scales from x0.05 to x2 at a long sample time: the squarings really differ between chips
    models = [
        base.replace(params={**base.params, "a1": base.params["a1"] / k, "a2": base.params["a2"] / k**2})
        for k in (0.05, 0.2, 1.0, 2.0)
    ]
    theta = np.stack([m.theta for m in models], axis=1)
    own = [squarings_for(augmented_norm(*m.state_space()[:2], 0.5)) for m in models]
    assert len(set(own)) > 1
    assert _squarings_all(models[0].structure, theta, 0.5).tolist() == own
    batch = HammersteinBatch(models, 0.5)
    for i, m in enumerate(models):
        ad, bd = m.discretise(0.5)
        np.testing.assert_array_equal(batch.Ad[i], ad)
        np.testing.assert_array_equal(batch.Bd[i], bd.ravel())


def test_a_local_cluster_finds_the_loop_built(tmp_path, monkeypatch):
    """Before a LocalCluster starts, the parent builds the loop once; its workers only load it."""
    from thermo_casadi.robustness.evaluate import Spec
    from thermo_casadi.robustness.execute import _build_loop_here, make_tasks

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    recipe = resolve_controller("default")
    tasks = make_tasks(recipe, SHORT, list(enumerate(_chips(3, seed=4))), Spec(), {}, chunk_size=2)
    _build_loop_here(tasks)
    built = list((tmp_path / "thermo_casadi" / "batch").glob("*-libbatch.so"))
    assert built == [compiled.batch_library(build_from_recipe(recipe))]


def test_chips_generators_are_seeded_in_c_as_python_seeds_them():
    """All chips' Mersenne Twisters seeded at once in C: ``random.Random(seed)``'s state, its uniforms.

    Integer arithmetic only (the doubles are 53-bit integers / 2**53), so exact on any CPU. The seeds
    are seeded 8 at a time where their keys have one length: here a run of 10 one-word keys, keys of
    2, 4 and 7 words, one of them alone between others.
    """
    lib = compiled.load_library(compiled.batch_library(build_from_recipe(resolve_controller("default"))))
    seeds = [0, 1, 2**32 + 5, 2**100 + 7, -5, 12345678901234567890, 1000003 * 7 + 12, 2**200 + 3]
    seeds += [*range(100, 110), 2**64 + 1, 7, 2**64 + 2, 2**220 + 9]
    states = compiled.mt_states(lib, seeds)
    for seed, state in zip(seeds, states, strict=True):
        assert state.tolist() == list(random.Random(seed).getstate()[1])
    # 1,500 draws in two calls cross two refills of the 624 words (two words a draw)
    drawn = np.hstack([compiled.mt_uniforms(lib, states, np.arange(len(seeds)), m) for m in (700, 800)])
    for seed, row in zip(seeds, drawn, strict=True):
        rng = random.Random(seed)
        assert row.tolist() == [rng.random() for _ in range(1500)]
    one_word = [0, 5, -5, 2**32 - 1, *range(20, 40)]  # all below 2**32: the keys made without lists
    for seed, state in zip(one_word, compiled.mt_states(lib, one_word), strict=True):
        assert state.tolist() == list(random.Random(seed).getstate()[1])


def test_a_batch_keeps_only_the_columns_asked_for():
    """The figures' columns alone: the same numbers as the full log, and nothing else is made."""
    from thermo_casadi.robustness.batch import FIGURE_COLUMNS

    law = build_from_recipe(resolve_controller("paper"))
    chips = _chips(5, seed=6)
    full = simulate_batch(law, chips, SHORT, engine="compiled", fan_policy="cooling")
    some = simulate_batch(
        law, chips, SHORT, engine="compiled", fan_policy="cooling", columns=(*FIGURE_COLUMNS, "fan")
    )
    assert sorted(some.columns) == sorted((*FIGURE_COLUMNS, "fan"))
    assert sorted(some.log(2)) == sorted(some.columns)
    for name in some.columns:
        np.testing.assert_array_equal(some.columns[name], full.columns[name], err_msg=name)
        np.testing.assert_array_equal(some.log(3)[name], full.log(3)[name], err_msg=name)
    with pytest.raises(ConfigError, match="columns: 'tmp_c' is not a batch column"):
        simulate_batch(law, chips, SHORT, columns=("tmp_c",))


def _lanes_off(monkeypatch, law, chips, program, **kwargs):
    monkeypatch.setattr(compiled, "LANE_PATH", False)
    try:
        return simulate_batch(law, chips, program, engine="compiled", **kwargs)
    finally:
        monkeypatch.setattr(compiled, "LANE_PATH", True)


@pytest.mark.parametrize("name", ["default", "paper", "linear_pi"])
def test_lane_path_is_the_chip_by_chip_loop_bit_for_bit(name, monkeypatch):
    """Chips stepped a group at a time in vectors give every column of the chip-by-chip loop, to the last bit.

    Two groups of :data:`compiled.LANES` chips on the lane path and 3 left over chip by chip. Some
    chips trip (the host's limit), one starts below 0 C (the film's Callendar-Van Dusen term sends its
    group through the chip-by-chip code while it is there), one has a board latch low enough to trip it.
    """
    law = build_from_recipe(resolve_controller(name))
    lanes_n = compiled.LANES
    chips = _chips(2 * lanes_n + 3, seed=7)
    chips[4] = chips[4].replace(model=chips[4].model.replace(ambient_c=-3.0))
    chips[lanes_n + 1] = chips[lanes_n + 1].replace(overtemp_c=88.0)
    limits = SafetyLimits(max_temperature_c=90.3)
    kwargs = {"final_hold_s": 1.0, "fan_policy": "cooling", "safety": limits}
    lanes = simulate_batch(law, chips, SHORT, engine="compiled", **kwargs)
    single = _lanes_off(monkeypatch, law, chips, SHORT, **kwargs)
    assert lanes.rows.tolist() == single.rows.tolist()
    assert lanes.status == single.status and lanes.trip_detail == single.trip_detail
    for col in lanes.columns:
        np.testing.assert_array_equal(lanes.columns[col], single.columns[col], err_msg=col)
    assert single.lane_rows.sum() == 0
    grouped = 2 * lanes_n
    assert lanes.lane_rows[grouped:].sum() == 0  # the 3 left over ran chip by chip
    assert lanes.lane_rows[:grouped].sum() > 0.8 * lanes.rows[:grouped].sum()
    alone = lanes.rows - lanes.lane_rows  # samples run chip by chip: sample 0 (the law's start), and
    assert alone[:lanes_n].min() >= 2  # ... the first group's while its chip 4 was below 0 C
    assert lanes.trip_reason[lanes_n + 1] == "board_fault" and "over_temperature" in lanes.trip_reason
    _assert_same(lanes, simulate_batch(law, chips, SHORT, engine="numpy", **kwargs))


def test_a_law_the_lanes_cannot_run_exactly_runs_chip_by_chip():
    """``exp`` of the parameters is computed once per chip; ``exp`` of the measurement has no lane path."""
    import casadi as ca

    from thermo_casadi.robustness.lanes import lane_law_source

    sp, temp, z, p = ca.SX.sym("sp"), ca.SX.sym("t"), ca.SX.sym("z", 2), ca.SX.sym("p", 2)
    diag = ca.vertcat(*([0] * 6))
    per_chip = ca.Function("law", [sp, temp, z, p], [ca.exp(-p[0] / p[1]) * (sp - temp), z, diag])
    source = lane_law_source(per_chip)
    assert source is not None
    lanes_loop = source[source.index("tcb_law_lanes") :]
    assert "exp(" in source and "exp(" not in lanes_loop  # computed before the lane loop
    measured = ca.Function("law", [sp, temp, z, p], [ca.exp(temp) * p[0], z, diag])
    assert lane_law_source(measured) is None


def test_a_loop_built_without_lanes_runs_every_chip_alone(tmp_path, monkeypatch):
    """A law with no lane path: the library has none, and its chips give the numpy batch's logs."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(compiled, "lane_law_source", lambda _law: None)
    law = build_from_recipe(resolve_controller("default"))
    assert "#define TCB_LANES" not in compiled.loop_source(law)
    chips = _chips(8, seed=3)
    alone = simulate_batch(law, chips, SHORT, engine="compiled")
    assert alone.lane_rows.sum() == 0
    _assert_same(alone, simulate_batch(law, chips, SHORT, engine="numpy"))


def test_a_later_batch_never_writes_over_a_live_results_columns(monkeypatch):
    """The loop's column memory is reused once a result is gone, and only then."""
    monkeypatch.setattr(compiled, "_POOL", compiled._BlockPool(2**30, 2**30))
    law = build_from_recipe(resolve_controller("default"))
    first = simulate_batch(law, _chips(20, seed=1), SHORT, engine="compiled")
    kept = {name: first.columns[name].copy() for name in first.columns}
    a_chip = {name: col.copy() for name, col in first.log(3).items()}
    second = simulate_batch(law, _chips(20, seed=2), SHORT, engine="compiled")  # other chips, same sizes
    assert not np.array_equal(second.columns["temperature_c"], kept["temperature_c"], equal_nan=True)
    first.columns._full.clear()  # made again from the loop's own columns, which a live result keeps
    for name, col in kept.items():
        np.testing.assert_array_equal(first.columns[name], col)
    for name, col in first.log(3).items():
        np.testing.assert_array_equal(col, a_chip[name])
    blocks = len(compiled._POOL._blocks)
    del first, second
    for _ in range(3):  # results dropped each time: their blocks go out again
        simulate_batch(law, _chips(20, seed=3), SHORT, engine="compiled")
    assert len(compiled._POOL._blocks) == blocks
    big = compiled._BlockPool(2**30, 1000)
    assert big.empty((10, 20)).base is None and not big._blocks  # beyond max_block: its own memory
