"""Numbers that judge a fit: cost, ISE, fit %, RMSE, AIC/FPE, standard errors, residual tests."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: Normal quantile of the residual-test confidence bands (99 %, as Ljung's ``resid``).
BAND_Z = 2.576
MAX_LAG = 25


def fit_metrics(
    y: Sequence[np.ndarray], yhat: Sequence[np.ndarray], dt_s: float, n_free: int
) -> dict[str, float]:
    """Quality numbers over one or several experiments.

    Parameters
    ----------
    y, yhat
        Measured and predicted temperature per experiment (C).
    dt_s
        Sample time (s).
    n_free
        Number of estimated parameters (for AIC, FPE and the residual variance).

    Returns
    -------
    dict
        ``v`` = 0.5/N sum r^2, ``ise_c2s`` = sum r^2 dt, ``fit_percent`` =
        100 (1 - ||r|| / ||y - mean y||) (mean per experiment), ``rmse_c``,
        ``aic`` = N ln(sum r^2 / N) + 2 p, ``fpe`` = (sum r^2/N)(1 + p/N)/(1 - p/N),
        ``sigma2`` = sum r^2 / (N - p), ``n_samples``.
    """
    r = np.concatenate([np.asarray(a) - np.asarray(b) for a, b in zip(y, yhat, strict=True)])
    dev = np.concatenate([np.asarray(a) - np.mean(a) for a in y])
    N = r.size
    sse = float(r @ r)
    p = n_free
    spread = float(np.linalg.norm(dev))
    return {
        "v": 0.5 * sse / N,
        "ise_c2s": sse * dt_s,
        "fit_percent": 100.0 * (1.0 - math.sqrt(sse) / spread) if spread > 0 else math.nan,
        "rmse_c": math.sqrt(sse / N),
        "aic": N * math.log(max(sse / N, 1e-300)) + 2 * p,
        "fpe": (sse / N) * (1 + p / N) / (1 - p / N) if p < N else math.inf,
        "sigma2": sse / (N - p) if p < N else math.inf,
        "n_samples": N,
    }


def covariance(J: np.ndarray, sigma2: float) -> tuple[np.ndarray, float]:
    """Parameter covariance ``sigma^2 (J^T J)^-1`` and the condition number of ``J^T J``.

    ``J`` is the Jacobian of the *predicted output* with respect to the
    estimated parameters in their own units.
    """
    H = J.T @ J
    cond = float(np.linalg.cond(H))
    return sigma2 * np.linalg.pinv(H, rcond=1e-15), cond


def correlation(cov: np.ndarray) -> np.ndarray:
    """Correlation matrix of a covariance matrix."""
    d = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    d[d == 0] = 1.0
    return cov / np.outer(d, d)


def residual_tests(
    residuals: Sequence[np.ndarray], inputs: Sequence[np.ndarray], max_lag: int = MAX_LAG
) -> dict:
    """Residual autocorrelation and residual-input cross-correlation with 99 % bands.

    Correlations are summed within each experiment (never across the joins)
    and normalised as in Ljung, *System identification* (1999), sec. 16.6.

    Returns
    -------
    dict
        ``lags``, ``autocorrelation`` (lags 0..M), ``cross_lags``,
        ``cross_correlation`` (lags -M..M; a positive lag: input leads), ``band``
        (the +- half width), ``autocorr_outside`` and ``cross_outside``
        (how many lags >= 1 / all lags fall outside the band).
    """
    N = sum(len(e) for e in residuals)
    ree = np.zeros(max_lag + 1)
    reu = np.zeros(2 * max_lag + 1)
    e_var = u_var = 0.0
    for e, u in zip(residuals, inputs, strict=True):
        e = np.asarray(e) - np.mean(e)
        u = np.asarray(u) - np.mean(u)
        e_var += float(e @ e)
        u_var += float(u @ u)
        for k in range(max_lag + 1):
            if k < e.size:
                ree[k] += float(e[k:] @ e[: e.size - k])
        for j, k in enumerate(range(-max_lag, max_lag + 1)):
            if abs(k) < e.size:
                reu[j] += float(e[k:] @ u[: u.size - k]) if k >= 0 else float(e[:k] @ u[-k:])
    ree = ree / e_var if e_var > 0 else ree
    reu = reu / math.sqrt(e_var * u_var) if e_var > 0 and u_var > 0 else reu
    band = BAND_Z / math.sqrt(N)
    return {
        "lags": list(range(max_lag + 1)),
        "autocorrelation": ree.tolist(),
        "cross_lags": list(range(-max_lag, max_lag + 1)),
        "cross_correlation": reu.tolist(),
        "band": band,
        "autocorr_outside": int(np.sum(np.abs(ree[1:]) > band)),
        "cross_outside": int(np.sum(np.abs(reu) > band)),
    }
