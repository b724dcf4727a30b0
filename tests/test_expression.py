"""Expressions: validation of the file format, torch vs sympy vs Operon agreement, gradients."""
import json

import numpy as np
import pytest
import sympy
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import random_trees
from mbrl_symbolic.models.expression import MAX_DEPTH, Expression, ExpressionError
from mbrl_symbolic.regressors import SINDyRegressor, fitted_expression
from pyoperon.sklearn import SymbolicRegressor


def test_json_round_trip_and_evaluation():
    # 0.5 * x0 + sin(x1) / 2
    e = Expression((("add",), ("mul",), ("const", 0.5), ("var", 0), ("div",), ("sin",), ("var", 1), ("const", 2.0)), 2)
    again = Expression.from_json(json.loads(json.dumps(e.to_json())), 2)
    assert again == e
    x = torch.tensor([[1.0, 0.3], [-2.0, 1.2]], dtype=torch.float64)
    got = e.compile(0)(x, torch.tensor(e.constants, dtype=torch.float64))
    torch.testing.assert_close(got, 0.5 * x[:, 0] + torch.sin(x[:, 1]) / 2)
    a, b = sympy.symbols("a b")
    assert sympy.simplify(e.to_sympy([a, b]) - (a / 2 + sympy.sin(b) / 2)) == 0


@pytest.mark.parametrize("nodes, message", [
    ([["frobnicate"], ["var", 0]], "unknown operator 'frobnicate'"),
    ([["__import__"], ["var", 0]], "unknown operator"),
    ([["var", 3]], r"variable index must be an int in \[0, 2\)"),
    ([["var", "0"]], "variable index"),
    ([["const", float("nan")]], "finite number"),
    ([["const", "1e3"]], "finite number"),
    ([["add"], ["var", 0]], "lacks operands"),
    ([["var", 0], ["var", 1]], "2 trees"),
    ([["sin", 1], ["var", 0]], "takes no value"),
    ([], "at least one node"),
    ("add(x, y)", "must be a list"),
])
def test_malformed_expressions_are_rejected(nodes, message):
    with pytest.raises(ExpressionError, match=message):
        Expression.from_json(nodes, 2)


def test_depth_is_bounded():
    nodes = [["sin"]] * (MAX_DEPTH + 1) + [["var", 0]]
    with pytest.raises(ExpressionError, match="deeper than"):
        Expression.from_json(nodes, 1)


@settings(max_examples=150, deadline=None)
@given(random_trees(), st.lists(st.floats(-3, 3), min_size=3, max_size=3))
def test_torch_matches_sympy(nodes, point):
    e = Expression(tuple(nodes), 3)
    x = torch.tensor([point], dtype=torch.float64)
    got = float(e.compile(0)(x, torch.tensor(e.constants, dtype=torch.float64))[0])
    symbols = sympy.symbols("x0 x1 x2")
    try:
        ref = complex(e.to_sympy(symbols).subs(dict(zip(symbols, point))).evalf())
    except (TypeError, ZeroDivisionError, ValueError):
        return  # sympy leaves zoo/nan unevaluable; torch then returns inf/nan, guarded downstream
    if not np.isfinite(got) or abs(ref.imag) > 1e-9 or not np.isfinite(ref.real):
        return  # outside the real domain (e.g. log of a negative): the ensemble's guard handles it
    assert got == pytest.approx(ref.real, rel=1e-6, abs=1e-6)


def _operon(random_state=0):
    return SymbolicRegressor(
        allowed_symbols="add,sub,mul,div,aq,pow,constant,variable,sin,cos,exp,abs,sqrt,log,tanh",
        population_size=200, generations=40, max_evaluations=20000, optimizer_iterations=2,
        n_threads=1, random_state=random_state)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_compiled_operon_model_matches_its_predict(seed, dtype):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-2, 2, (300, 3))
    y = np.cos(2 * X[:, 0]) * np.exp(np.abs(X[:, 1]) / 3) + X[:, 2] / (X[:, 0] + 3)
    est = _operon(seed).fit(X, y)
    e = fitted_expression(est, 3)
    X_test = rng.uniform(-2, 2, (2000, 3))
    ref = est.predict(X_test).astype(np.float64)
    got = e.compile(0)(torch.tensor(X_test, dtype=dtype), torch.tensor(e.constants, dtype=dtype)).double().numpy()
    finite = np.isfinite(ref)
    tol = 1e-5 if dtype == torch.float64 else 1e-4
    np.testing.assert_allclose(got[finite], ref[finite], rtol=tol, atol=tol * np.abs(ref[finite]).max())


def test_gradients_with_respect_to_inputs_and_constants():
    e = Expression((("mul",), ("const", 2.0), ("sin",), ("var", 0)), 1)
    x = torch.tensor([[0.3], [1.1]], dtype=torch.float64, requires_grad=True)
    c = torch.tensor(e.constants, dtype=torch.float64, requires_grad=True)
    e.compile(0)(x, c).sum().backward()
    torch.testing.assert_close(x.grad[:, 0], 2.0 * torch.cos(x.detach()[:, 0]))
    torch.testing.assert_close(c.grad, torch.sin(x.detach()[:, 0]).sum().reshape(1))


def test_sindy_adapter_recovers_a_sparse_law():
    rng = np.random.default_rng(0)
    X = rng.uniform(-2, 2, (200, 2))
    y = 0.5 * X[:, 0] * X[:, 1] - 2.0 * np.sin(X[:, 1])
    est = SINDyRegressor(degree=2, n_frequencies=1, threshold=0.05).fit(X, y)
    e = fitted_expression(est, 2)
    got = e.compile(0)(torch.tensor(X), torch.tensor(e.constants, dtype=torch.float64)).numpy()
    np.testing.assert_allclose(got, est.predict(X), atol=1e-10)
    np.testing.assert_allclose(got, y, atol=1e-6)
    assert len(e.constants) <= 4  # sparse: two terms (plus unit constants inside sin(1*x))


def test_unknown_regressor_type_is_explained():
    class NoExpression:
        def fit(self, X, y):
            return self

        def predict(self, X):
            return X[:, 0]

    with pytest.raises(TypeError, match="exposes no `expression_`"):
        fitted_expression(NoExpression().fit(None, None), 1)
