"""Offset-free state estimation: a Kalman filter on the model augmented with a disturbance state.

Two disturbance models (``MpcSettings.disturbance``):

``gain`` (default)
    a gain error ``theta`` on the heater: ``x+ = Ad x + Bd (1 + theta) q``.
    A wrong gain, a plant that is a different model, a different heater
    resistance all change the steady-state heat per ``q``; as a *gain* the
    error is the same at 55, 72 and 95 C, so what is learnt on one hold
    carries over to the next transition instead of being re-learnt.
``input``
    an additive input disturbance ``d``: ``x+ = Ad x + Bd (q + d)`` (the
    textbook choice; every set point change needs a new ``d``).

Both are linear in the state once the applied ``q_k`` is known, so the
filter is the ordinary Kalman filter on the augmented model
``z = [x; delta]`` with ``A_k = [[Ad, Bd g_k], [0, 1]]`` (``g_k = q_k`` for
``gain``, 1 for ``input``)::

    z+ = A_k z + [Bd q_k; 0] + w,   w ~ N(0, Q);     y = [C, 0] z + ambient + e,   e ~ N(0, R)

Its gains come from the noise level, not by hand: ``R = noise_c^2``;
``Q = diag(state_noise_c^2 .. , sigma_delta^2)`` with ``sigma_delta`` the
per-sample random walk of the disturbance (``disturbance_rate`` per s).
The covariance is propagated every sample (3 x 3: microseconds). With the
disturbance in the model, a steady error cannot persist: any constant
residual moves ``delta`` until prediction and measurement agree.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from ..model import HammersteinModel

DisturbanceKind = Literal["gain", "input"]
DISTURBANCE_KINDS: tuple[str, ...] = ("gain", "input")
#: The gain error is kept within this range (a plant outside it is not this model).
THETA_RANGE = (-0.6, 1.5)


def kalman_gain(
    A: np.ndarray, C: np.ndarray, Q: np.ndarray, R: float, iterations: int = 20000, tol: float = 1e-13
) -> tuple[np.ndarray, np.ndarray]:
    """Stationary filter gain ``L`` (measurement update) and prior covariance ``P``.

    Iterates ``P = A (P - P C' (C P C' + R)^-1 C P) A' + Q`` to a fixed point.

    Parameters
    ----------
    A, C
        State transition and output matrices.
    Q
        Process noise covariance.
    R
        Measurement noise variance.
    iterations, tol
        Fixed-point iteration limit and tolerance.

    Returns
    -------
    tuple
        ``(L, P)``.
    """
    n = A.shape[0]
    C = np.reshape(C, (1, n))
    P = np.eye(n)
    for _ in range(iterations):
        S = (C @ P @ C.T).item() + R
        K = P @ C.T / S
        P_new = A @ (P - K @ C @ P) @ A.T + Q
        if np.max(np.abs(P_new - P)) <= tol * max(1.0, np.max(np.abs(P))):
            P = P_new
            break
        P = P_new
    S = (C @ P @ C.T).item() + R
    return (P @ C.T / S).ravel(), 0.5 * (P + P.T)


class DisturbanceKalmanFilter:
    """Estimates the model state and a disturbance from noisy temperatures.

    Parameters
    ----------
    model
        The controller's model.
    kind
        ``gain`` or ``input`` (see the module docstring).
    noise_c
        Measurement noise standard deviation, C.
    disturbance_rate
        Expected drift of the disturbance per second: fraction of gain per s
        (``gain``), or C/s of output (``input``, converted through the DC gain).
    state_noise_c
        Process noise per state and sample, C.
    """

    def __init__(
        self,
        model: HammersteinModel,
        kind: DisturbanceKind,
        noise_c: float,
        disturbance_rate: float,
        state_noise_c: float,
    ) -> None:
        if kind not in DISTURBANCE_KINDS:
            raise ValueError(f"kind = {kind!r}: expected one of {', '.join(DISTURBANCE_KINDS)}")
        self.model = model
        self.kind = kind
        self.Ad, Bd = model.discretise()
        self.Bd = Bd.ravel()
        _, _, C = model.state_space()
        n = self.Ad.shape[0]
        self.n = n
        self.C = np.concatenate([np.asarray(C).ravel(), [0.0]])
        per_s = disturbance_rate if kind == "gain" else disturbance_rate / model.dc_gain()
        sigma_d = per_s * model.dt_s
        self.Q = np.diag([state_noise_c**2] * n + [sigma_d**2])
        self.R = noise_c**2
        self.z = np.zeros(n + 1)
        self.reset(model.ambient_c)

    def _transition(self, q: float) -> np.ndarray:
        A = np.zeros((self.n + 1, self.n + 1))
        A[: self.n, : self.n] = self.Ad
        A[: self.n, self.n] = self.Bd * (q if self.kind == "gain" else 1.0)
        A[self.n, self.n] = 1.0
        return A

    def reset(self, temperature_c: float) -> None:
        """Start at the steady state that explains ``temperature_c``, with no disturbance."""
        A, B, _ = self.model.state_space()
        x_per_q = np.linalg.solve(-A, B.ravel())
        q_ss = (temperature_c - self.model.ambient_c) / self.model.dc_gain()
        self.z = np.concatenate([x_per_q * q_ss, [0.0]])
        self.P = np.diag([self.Q[0, 0]] * self.n + [0.2**2 if self.kind == "gain" else 1.0])
        self._predicted = False

    @property
    def disturbance(self) -> float:
        """The estimated ``theta`` (gain) or ``d`` (input, in q units)."""
        return float(self.z[self.n])

    def update(self, temperature_c: float) -> tuple[np.ndarray, float]:
        """Measurement update with the temperature of this sample: ``(x_hat, disturbance)``."""
        if self._predicted:
            S = float(self.C @ self.P @ self.C) + self.R
            K = self.P @ self.C / S
            innovation = temperature_c - self.model.ambient_c - float(self.C @ self.z)
            self.z = self.z + K * innovation
            self.P = self.P - np.outer(K, self.C @ self.P)
            self.P = 0.5 * (self.P + self.P.T)
            if self.kind == "gain":
                self.z[self.n] = min(max(self.z[self.n], THETA_RANGE[0]), THETA_RANGE[1])
        return self.z[: self.n].copy(), float(self.z[self.n])

    def predict(self, q_applied: float) -> None:
        """Time update with the ``q`` the heater holds over the coming sample."""
        A = self._transition(q_applied)
        self.z = A @ self.z + np.concatenate([self.Bd * q_applied, [0.0]])
        self.P = A @ self.P @ A.T + self.Q
        self._predicted = True

    def stationary_gain(self, q: float) -> np.ndarray:
        """The stationary Kalman gain at a constant heater ``q`` (for reports)."""
        return kalman_gain(self._transition(q), self.C, self.Q, self.R)[0]
