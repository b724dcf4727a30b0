"""The regressor adapters: what they learn, and the checks that fail a bad node before any fit."""
import numpy as np
import pytest
import torch

from conftest import TINY_OPERON
from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.evaluation import compile_expression
from mbrl_symbolic.regressors import OperonRegressor, SINDyRegressor, check_regressor, fitted_expression


def test_sindy_adapter_recovers_a_sparse_law():
    rng = np.random.default_rng(0)
    X = rng.uniform(-2, 2, (200, 2))
    y = 0.5 * X[:, 0] * X[:, 1] - 2.0 * np.sin(X[:, 1])
    est = SINDyRegressor(degree=2, n_frequencies=1, threshold=0.05).fit(X, y)
    e = fitted_expression(est)
    got = compile_expression(e, 0)(torch.tensor(X), torch.tensor(e.constants, dtype=torch.float64)).numpy()
    np.testing.assert_allclose(got, est.predict(X), atol=1e-10)
    np.testing.assert_allclose(got, y, atol=1e-6)
    assert len(e.constants) <= 4  # sparse: two terms (plus unit constants inside sin(1*x))


def test_operon_adapter_exposes_the_law_it_found():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (100, 2))
    est = OperonRegressor(**{k: v for k, v in TINY_OPERON.items() if k != "_target_"}, random_state=0)
    e = fitted_expression(est.fit(X, X[:, 0] + 0.02 * X[:, 1]))
    got = compile_expression(e, 0)(torch.tensor(X), torch.tensor(e.constants, dtype=torch.float64)).numpy()
    np.testing.assert_allclose(got, X[:, 0] + 0.02 * X[:, 1], atol=1e-6)


def test_an_estimator_without_an_expression_is_explained():
    class NoExpression:
        def fit(self, X, y):
            return self

        def predict(self, X):
            return X[:, 0]

    with pytest.raises(TypeError, match="exposes no `expression_`"):
        fitted_expression(NoExpression().fit(None, None))


@pytest.mark.parametrize("node, message", [
    (dict(TINY_OPERON, allowed_symbols="add,mul,frobnicate"), "unknown symbol.*'frobnicate'"),
    (dict(TINY_OPERON, population_size=0), "population_size must be a positive integer"),
    (dict(TINY_OPERON, optimizer_iterations=-1), "optimizer_iterations must be a non-negative integer"),
    (dict(TINY_OPERON, no_such_key=1), "cannot build mbrl_symbolic.regressors.OperonRegressor"),
    ({"_target_": "mbrl_symbolic.regressors.SINDyRegressor", "degree": 0}, "SINDyRegressor needs degree >= 1"),
    ({"_target_": "no.such.Regressor"}, "cannot build no.such.Regressor"),
    ({"_target_": "builtins.dict"}, r"has no fit\(\) method"),
    ({"population_size": 10}, "needs a _target_"),
])
def test_bad_regressor_nodes_are_configuration_errors(node, message):
    with pytest.raises(ConfigError, match=message):
        check_regressor(node)


def test_which_regressors_take_a_time_budget():
    assert check_regressor(TINY_OPERON)[1] is True
    assert check_regressor({"_target_": "mbrl_symbolic.regressors.SINDyRegressor"})[1] is False
