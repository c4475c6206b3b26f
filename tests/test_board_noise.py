"""The boards' noise transform: fdlibm's log, sin and cos in IEEE operations, the same in numpy and C.

The simulated board, the firmware's analogue model and the batch draw their
Gaussian noise through ``board.noise.gauss_blocks``; the compiled batch loop
does the same operations in C (``robustness/c/gauss.c``). These tests hold
the two to the bit (on any CPU: ``.ci/run`` reruns this file with numpy's
SIMD dispatch cut down) and the functions to the C library's within an ulp.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from thermo_casadi.board.noise import GAUSS_ATOL, TWO_PI, BoardNoise, gauss_blocks, log_unit, sincos_turn
from thermo_casadi.robustness import compiled
from thermo_casadi.robustness.controller import build_from_recipe, resolve_controller

#: Uniforms at the transform's edges: 0, the smallest, quadrant boundaries of the angle, the top.
EDGES = [0.0, 2.0**-53, 2.0**-30, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 0.5 - 2.0**-53]
EDGES += [1.0 - 2.0**-53, 1.0 - 2.0**-30, math.nextafter(0.125, 0), math.nextafter(0.625, 1)]


def _ulps(got: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """|got - ref| in units of the last place of ref (of the smallest normal at 0)."""
    return np.abs(got - ref) / np.spacing(np.maximum(np.abs(ref), np.finfo(float).tiny))


@pytest.fixture(scope="module")
def lib():
    return compiled.load_library(compiled.batch_library(build_from_recipe(resolve_controller("default"))))


def _uniforms(n: int, seed: int) -> np.ndarray:
    return np.concatenate([EDGES, np.random.default_rng(seed).random(n), EDGES[::-1]])


def test_log_sin_cos_are_within_an_ulp_of_the_c_library():
    u = _uniforms(200_000, 3)
    y = 1.0 - u
    assert _ulps(log_unit(y), np.array([math.log(v) for v in y])).max() <= 1.0
    x = u * TWO_PI
    sin, cos = sincos_turn(x)
    assert _ulps(sin, np.array([math.sin(v) for v in x])).max() <= 1.0
    assert _ulps(cos, np.array([math.cos(v) for v in x])).max() <= 1.0
    # the values a sum of two rounded parts gets wrong first: results near 0 keep their digits
    near_zero = np.array([math.pi, math.pi / 2, 1.5 * math.pi, math.nextafter(math.pi, 0)])
    sin, cos = sincos_turn(near_zero)
    assert _ulps(sin, np.array([math.sin(v) for v in near_zero])).max() <= 1.0
    assert _ulps(cos, np.array([math.cos(v) for v in near_zero])).max() <= 1.0
    assert log_unit(np.array([1.0]))[0] == 0.0


def test_c_transform_is_numpys_to_the_bit(lib):
    u = _uniforms(100_001, 4)[:-1]  # even: pairs
    z = np.empty_like(u)
    lib.tcb_gauss(u.size // 2, u, z)
    expected = 0.0 + gauss_blocks(u[None, :])[0] * 1.0
    assert z.tobytes() == expected.tobytes()


def test_c_noise_blocks_are_the_boards_stream(lib):
    """``tcb_noise``: each chip's generator, scaled, in its row; the board's ``BoardNoise`` to the bit."""
    seeds, stds = [3, 2**40 + 1, 0, 99], np.array([0.02, 0.5, 0.01, 1.0])
    states = compiled.mt_states(lib, seeds)
    out = np.zeros((4, compiled.SEGMENT))
    rows = np.array([3, 0, 1], dtype=np.int64)  # chip 2 stopped: its row stays as it was
    blocks = []
    for _ in range(5):  # 1,280 draws: two refills of the 624 words
        assert lib.tcb_noise(3, rows, rows, states, compiled.SEGMENT, stds, out) == 0
        blocks.append(out.copy())
    drawn = np.hstack(blocks)
    for chip in rows:
        board = BoardNoise(seeds[chip])
        assert drawn[chip].tolist() == [board.gauss(0.0, stds[chip]) for _ in range(drawn.shape[1])]
    assert not drawn[2].any()
    assert lib.tcb_noise(1, rows, rows, states, 7, stds, out) == -1  # odd: refused, nothing drawn


def test_the_stream_is_random_gauss_to_an_ulp_or_two():
    for seed in (1, 2**33 + 9):
        board, rng = BoardNoise(seed), random.Random(seed)
        mine = np.array([board.gauss(0.0, 1.0) for _ in range(20_000)])
        theirs = np.array([rng.gauss(0.0, 1.0) for _ in range(20_000)])
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=GAUSS_ATOL)
        assert 0.8 < np.mean(mine == theirs) < 1.0  # most equal, some an ulp apart: not another sequence
