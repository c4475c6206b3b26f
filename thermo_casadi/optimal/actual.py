"""The minimum time of a transition as a run meets it: from the actual state, with the preview.

The older definition (:func:`~thermo_casadi.optimal.limits.minimum_times`)
starts every transition from the *steady state* of its first temperature and
lets the heater act only from the set-point change on. A run is in neither
situation: after Fig. 10's 10 s hold at 95 C the slow mode is not fully
charged, so the chip cools faster than from the steady state, and a
controller with a preview (the MPC) may start moving before the change.
Ratios settle / minimum below 1 came out of that. Here the limit is solved

* from the plant state at the moment the controller could first act on the
  change: the state at the set-point change, or ``preview`` samples earlier
  (the controller sees that far ahead), and
* with the preview: at the samples before the change the temperature must
  stay within ``hold_tol_c`` of the old set point (the MPC's own rule); the
  heater may act from the first previewed sample on, and the minimum time is
  counted from the set-point change.

The problem is a linear program on the sample grid in the model input ``q``
(``x_{k+1} = Ad x_k + Bd q_k``): enter ``+-band`` at sample ``N`` and stay
there for a tail; bisection on ``N``. For a power input the heater bound is
``q_k <= 1000 v_max_v^2 / R(y_k)`` -- it falls as the film heats. ``1 / R`` is
convex in ``T``, so its tangent at a guess lies below it: the LP with the
tangent bound is an inner approximation (every solution it finds can be
applied). The guess is the last feasible solution of the bisection (a ramp
at first); 20 C away from the tangent point the bound is off by ~0.3 %.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..deprecation import renamed_kwargs
from ..errors import ThermoCasadiError
from ..model import HammersteinModel
from ..model.discretize import augmented_norm, squarings_for, zoh
from ..model.film import MW_PER_W, Film
from .grid import _lp, prediction_matrices

#: Default tail in s during which the temperature must stay in the band.
TAIL_S = 5.0


@dataclass(frozen=True)
class LinearPlant:
    """A plant linear in its input ``q`` on the sample grid, with the heater's bound on ``q``.

    Attributes
    ----------
    Ad, Bd, C
        ``x_{k+1} = Ad x_k + Bd q_k``, ``y_k = C x_k + ambient_c``.
    ambient_c
        Output with ``x = 0``.
    dt_s
        Sample time.
    q_bound
        ``y -> (q_max(y), d q_max / d y)``: the heater's limit at temperature ``y``.
    name
        Label in reports.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    ambient_c: float
    dt_s: float
    q_bound: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    name: str = "plant"

    def steady_state(self, temperature_c: float) -> np.ndarray:
        """The state that holds ``temperature_c`` with a constant input."""
        n = self.Ad.shape[0]
        x_unit = np.linalg.solve(np.eye(n) - self.Ad, self.Bd.ravel())
        return x_unit * (temperature_c - self.ambient_c) / float(self.C @ x_unit)


def _power_bound(film: Film, v_max_v: float, poly: Callable[[np.ndarray], np.ndarray] | None = None):
    """``q_max(y)`` and its slope for a power input ``P = 1000 v_max_v^2 / R(y)`` (then ``q = poly(P)``)."""

    def bound(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        y = np.asarray(y, dtype=float)
        r = film.resistance(y)
        dr = film.r0_ohm * (film.a_per_c + 2 * film.b_per_c2 * y)
        p = MW_PER_W * v_max_v**2 / r
        dp = -p * dr / r
        if poly is None:
            return p, dp
        h = 1e-6 * np.maximum(1.0, p)
        return poly(p), (poly(p + h) - poly(p - h)) / (2 * h) * dp

    return bound


@renamed_kwargs({"v_max": "v_max_v"})
def model_plant(model: HammersteinModel, v_max_v: float, dt_s: float | None = None) -> LinearPlant:
    """The controller's model as a :class:`LinearPlant` (used where the true plant is unknown).

    Parameters
    ----------
    model
        Hammerstein model (``v``, ``v2`` or ``power`` input).
    v_max_v
        Heater limit in V.
    dt_s
        Sample time (default: the model's).
    """
    m = model if dt_s is None else model.replace(dt_s=float(dt_s))
    Ad, Bd = m.discretise()
    _, _, C = m.state_space()
    if m.structure.input == "power":
        bound = _power_bound(m.require_film(), v_max_v, lambda p: np.asarray(m.q_of_v(p), dtype=float))
    else:
        q_max = float(m.q_of_v(v_max_v))

        def bound(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            y = np.asarray(y, dtype=float)
            return np.full(y.shape, q_max), np.zeros(y.shape)

    return LinearPlant(
        Ad, Bd.ravel(), np.asarray(C).ravel(), float(m.ambient_c), float(m.dt_s), bound, m.name
    )


@renamed_kwargs({"v_max": "v_max_v"})
def network_plant(
    A: np.ndarray, b_per_w: np.ndarray, ambient_c: float, film: Film, v_max_v: float, dt_s: float, name: str
) -> LinearPlant:
    """A thermal network ``d(dT)/dt = A dT + b P`` (node 1 the film) as a :class:`LinearPlant` in mW.

    Parameters
    ----------
    A, b_per_w
        Continuous-time matrices of the temperature rises, ``b`` per W.
    ambient_c
        Ambient temperature.
    film
        The film: the heater bound is ``1000 v_max_v^2 / R(T1)``.
    v_max_v, dt_s
        Heater limit (V) and sample time (s; exact zero-order hold in ``P``).
    name
        Label.

    Returns
    -------
    LinearPlant
    """
    n = A.shape[0]
    # the model package's exact ZOH (scipy is not a dependency of the package)
    B = np.asarray(b_per_w, dtype=float).reshape(n, 1) / MW_PER_W
    Ad, Bd = zoh(ca.DM(A), ca.DM(B), dt_s, squarings_for(augmented_norm(A, B, dt_s)))
    C = np.zeros(n)
    C[0] = 1.0
    bound = _power_bound(film, v_max_v)
    return LinearPlant(np.asarray(Ad), np.asarray(Bd).ravel(), C, float(ambient_c), float(dt_s), bound, name)


@dataclass(frozen=True)
class ActualLimit:
    """The minimum time of one transition from the actual state.

    Attributes
    ----------
    time_s
        Samples from the set-point change until the band is entered for good, times ``dt``.
    q, temperature_c
        The optimal input from the first sample it may act (``preview`` samples
        before the change) and the predicted output (one sample more).
    preview
        Samples of preview used.
    """

    time_s: float
    q: np.ndarray
    temperature_c: np.ndarray
    preview: int


def minimum_time_from(
    plant: LinearPlant,
    x0: np.ndarray,
    from_c: float,
    to_c: float,
    *,
    band_c: float = 0.5,
    tail_s: float = TAIL_S,
    max_s: float = 10.0,
    preview: int = 0,
    hold_tol_c: float = 0.01,
) -> ActualLimit:
    """Fewest samples after a set-point change to enter ``to_c +- band_c`` and stay there.

    Parameters
    ----------
    plant
        The plant (true plant, or the controller's model).
    x0
        Its state at the first sample the controller can act on the change
        (``preview`` samples before it).
    from_c, to_c
        Old and new set point.
    band_c, tail_s, max_s
        Band, how long to stay in it, longest time searched.
    preview
        Samples the controller sees ahead; during them the output stays within
        ``hold_tol_c`` of ``from_c`` (or of where it already is, if farther).
    hold_tol_c
        Band around the old set point during the preview.

    Returns
    -------
    ActualLimit

    Raises
    ------
    ThermoCasadiError
        If the band is not reachable within ``max_s``.
    """
    x0 = np.asarray(x0, dtype=float).ravel()
    tail = max(1, round(tail_s / plant.dt_s))
    n_max = max(1, round(max_s / plant.dt_s))
    y0 = float(plant.C @ x0 + plant.ambient_c)
    guess: dict[str, np.ndarray] = {}

    def feasible(n: int) -> np.ndarray | None:
        H = preview + n + tail
        F, G = prediction_matrices(plant.Ad, plant.Bd, plant.C, H)
        free = F @ x0 + plant.ambient_c
        rows, lo, hi = [], [], []
        if preview > 1:  # samples before the change (the change sample has the new target)
            tol = max(hold_tol_c, abs(y0 - from_c) + 1e-6)
            k = np.arange(1, preview)
            rows.append(G[k])
            lo.append(from_c - tol - free[k])
            hi.append(from_c + tol - free[k])
        k = np.arange(preview + n, H + 1)
        rows.append(G[k])
        lo.append(to_c - band_c - free[k])
        hi.append(to_c + band_c - free[k])
        y_bar = guess.get("y")
        if y_bar is None or y_bar.size != H:
            y_bar = np.interp(np.arange(H), [0, preview + n, H], [y0, to_c, to_c])
        value, slope = plant.q_bound(y_bar)
        # q_k <= value_k + slope_k (y_k - y_bar_k), y_k = free_k + G_k q
        A_b = np.eye(H) - slope[:, None] * G[:H]
        u_b = value + slope * (free[:H] - y_bar)
        A = np.vstack([*rows, A_b])
        lba = np.concatenate([*lo, np.full(H, -np.inf)])
        uba = np.concatenate([*hi, u_b])
        ub_q = np.maximum(value + np.abs(slope) * 200.0, 1e-9)  # a box that never binds
        q = _lp(np.ones(H), A, lba, uba, np.zeros(H), ub_q)
        if q is not None:
            guess["y"] = (free + G @ q)[:H]
        return q

    # doubling search from a few samples (small LPs for the short transitions), then bisection
    lo_n, hi_n, best = -1, 4, None
    while best is None:
        hi_n = min(hi_n, n_max)
        best = feasible(hi_n)
        if best is None:
            if hi_n == n_max:
                raise ThermoCasadiError(
                    f"{from_c} -> {to_c} C within +-{band_c} C: not reachable within {max_s} s "
                    "from the actual state"
                )
            lo_n, hi_n = hi_n, 2 * hi_n
    while hi_n - lo_n > 1:
        mid = (lo_n + hi_n) // 2
        sol = feasible(mid)
        if sol is None:
            lo_n = mid
        else:
            hi_n, best = mid, sol
    F, G = prediction_matrices(plant.Ad, plant.Bd, plant.C, best.size)
    y = F @ x0 + G @ best + plant.ambient_c
    return ActualLimit(hi_n * plant.dt_s, best, y, preview)


def replay_states(plant: LinearPlant, q: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """States ``x_0 .. x_N`` of ``plant`` under the input sequence ``q`` (``N`` values)."""
    x = np.asarray(x0, dtype=float).ravel()
    out = [x]
    for qk in np.asarray(q, dtype=float):
        x = plant.Ad @ x + plant.Bd * qk
        out.append(x)
    return np.array(out)
