"""Robustness of the sampled linear loop: gain and phase margins, sensitivity peak.

The loop is ``L(z) = C(z) G(z)`` with ``G(z) = C (zI - Ad)^-1 Bd`` the exact
zero-order hold of the model's linear part and ``C(z)`` the PI of
:func:`.pi.pi_transfer_coefficients`, evaluated on ``z = exp(j w dt)`` for
``w`` up to the Nyquist frequency ``pi / dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model import HammersteinModel
from .pi import Discretisation, pi_transfer_coefficients


@dataclass(frozen=True)
class LoopMargins:
    """Robustness figures of the linear loop.

    Attributes
    ----------
    gain_margin
        Factor by which the loop gain can grow before instability (``inf`` if the
        phase never crosses -180 degrees below Nyquist).
    phase_margin_deg
        Phase margin in degrees at the gain crossover.
    crossover_rad_s
        Gain crossover frequency in rad/s.
    sensitivity_peak
        ``Ms = max |1 / (1 + L)|`` (1/Ms is the distance of the Nyquist curve to -1).
    """

    gain_margin: float
    phase_margin_deg: float
    crossover_rad_s: float
    sensitivity_peak: float


def loop_frequency_response(
    model: HammersteinModel,
    kc: float,
    ti_s: float,
    dt_s: float,
    discretisation: Discretisation,
    w: np.ndarray,
) -> np.ndarray:
    """``L(exp(j w dt))`` of the sampled PI loop on the frequencies ``w``.

    Parameters
    ----------
    model
        Model whose linear part is the plant.
    kc, ti_s
        PI gains.
    dt_s
        Sample time in s.
    discretisation
        ``"before"`` or ``"after"`` (see :mod:`.pi`).
    w
        Frequencies in rad/s.

    Returns
    -------
    numpy.ndarray
        Complex loop gain at each frequency.
    """
    Ad, Bd = model.discretise(dt_s)
    n = Ad.shape[0]
    c = np.zeros(n)
    c[-1] = 1.0
    z = np.exp(1j * w * dt_s)
    G = np.array([c @ np.linalg.solve(zk * np.eye(n) - Ad, Bd.ravel()) for zk in z])
    num, den = pi_transfer_coefficients(kc, ti_s, dt_s, discretisation)
    return np.polyval(num, z) / np.polyval(den, z) * G


def loop_margins(
    model: HammersteinModel, kc: float, ti_s: float, dt_s: float, discretisation: Discretisation = "before"
) -> LoopMargins:
    """Gain/phase margin and sensitivity peak of the PI on ``model``'s linear part.

    Parameters
    ----------
    model
        The plant's model.
    kc, ti_s
        PI gains.
    dt_s
        Sample time in s.
    discretisation
        ``"before"`` or ``"after"``.

    Returns
    -------
    LoopMargins
    """
    w = np.logspace(-3, math.log10(math.pi / dt_s), 4000)
    L = loop_frequency_response(model, kc, ti_s, dt_s, discretisation, w)
    ms = float(np.max(np.abs(1 / (1 + L))))
    mag = np.abs(L)
    phase = np.unwrap(np.angle(L))
    pm, wc = float("inf"), float("nan")
    cross = np.nonzero((mag[:-1] >= 1) & (mag[1:] < 1))[0]
    if cross.size:
        i = cross[0]
        f = (mag[i] - 1) / (mag[i] - mag[i + 1])
        wc = float(w[i] + f * (w[i + 1] - w[i]))
        ph = phase[i] + f * (phase[i + 1] - phase[i])
        pm = float(math.degrees(ph) + 180.0)
    gm = float("inf")
    below = np.nonzero((phase[:-1] > -math.pi) & (phase[1:] <= -math.pi))[0]
    if below.size:
        i = below[0]
        f = (phase[i] + math.pi) / (phase[i] - phase[i + 1])
        gm = float(1 / (mag[i] + f * (mag[i + 1] - mag[i])))
    return LoopMargins(gm, pm, wc, ms)
