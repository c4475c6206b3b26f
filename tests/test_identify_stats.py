"""Fit metrics and residual tests against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from thermo_casadi.identify.stats import correlation, covariance, fit_metrics, residual_tests


def test_fit_metrics_match_their_definitions():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    yhat = np.array([1.5, 2.0, 2.0, 4.0])
    m = fit_metrics([y], [yhat], dt_s=0.5, n_free=1)
    sse = 0.25 + 0 + 1.0 + 0
    assert m["v"] == pytest.approx(0.5 * sse / 4)
    assert m["ise_c2s"] == pytest.approx(sse * 0.5)
    assert m["rmse_c"] == pytest.approx(math.sqrt(sse / 4))
    assert m["fit_percent"] == pytest.approx(100 * (1 - math.sqrt(sse) / math.sqrt(5.0)))
    assert m["aic"] == pytest.approx(4 * math.log(sse / 4) + 2)
    assert m["fpe"] == pytest.approx(sse / 4 * (1 + 1 / 4) / (1 - 1 / 4))
    assert m["sigma2"] == pytest.approx(sse / 3)


def test_fit_percent_uses_each_experiments_own_mean():
    a, b = np.array([0.0, 2.0]), np.array([10.0, 12.0])
    m = fit_metrics([a, b], [a + 0.1, b + 0.1], 1.0, 1)
    assert m["fit_percent"] == pytest.approx(100 * (1 - math.sqrt(4 * 0.01) / 2.0))


def test_covariance_of_a_linear_regression_is_the_textbook_one():
    rng = np.random.default_rng(0)
    J = rng.standard_normal((200, 3))
    cov, cond = covariance(J, sigma2=0.04)
    np.testing.assert_allclose(cov, 0.04 * np.linalg.inv(J.T @ J), rtol=1e-10)
    corr = correlation(cov)
    np.testing.assert_allclose(np.diag(corr), 1.0)
    assert cond == pytest.approx(np.linalg.cond(J.T @ J))


def test_white_residuals_pass_and_coloured_residuals_fail_the_whiteness_test():
    rng = np.random.default_rng(1)
    e = rng.standard_normal(5000)
    u = rng.standard_normal(5000)
    white = residual_tests([e], [u])
    assert white["autocorrelation"][0] == pytest.approx(1.0)
    assert white["band"] == pytest.approx(2.576 / math.sqrt(5000))
    assert white["autocorr_outside"] <= 1 and white["cross_outside"] <= 2
    coloured = np.convolve(e, np.ones(5) / 5, mode="same")  # moving average: correlated over 4 lags
    leaky = coloured + 0.5 * np.roll(u, 3)  # and the input leaks in with a delay of 3 samples
    bad = residual_tests([leaky], [u])
    assert bad["autocorr_outside"] >= 4
    k = bad["cross_lags"].index(3)
    assert bad["cross_correlation"][k] > 10 * bad["band"]
