"""Evaluation: Operon's own evaluator, sympy and numpy as oracles for the compiled torch graphs,
and the guard between the expressions and the planner."""
import numpy as np
import pyoperon
import pytest
import sympy
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import TINY_OPERON, random_trees
from mbrl_symbolic import SymbolicEnsemble
from mbrl_symbolic.equations import to_sympy
from mbrl_symbolic.evaluation import TracedEvaluator, compile_expression
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.regressors import OperonRegressor
from mbrl_symbolic.regressors.operon import tree_expression

UNARY = ["Abs", "Acos", "Asin", "Atan", "Cbrt", "Ceil", "Cos", "Cosh", "Exp", "Floor", "Log", "Logabs", "Log1p",
         "Sin", "Sinh", "Sqrt", "Sqrtabs", "Square", "Tan", "Tanh"]
BINARY = ["Add", "Sub", "Mul", "Div", "Aq", "Pow", "Powabs", "Fmin", "Fmax"]


def _evaluate(e: Expression, x: torch.Tensor) -> torch.Tensor:
    return compile_expression(e, 0)(x, torch.tensor(e.constants, dtype=x.dtype))


def _operon_case(name: str, arity: int, weights=(1.0, 2.0, 0.5)):
    """An Operon tree ``name`` over the variables X1.. (postfix: first child just left of its parent)."""
    rng = np.random.default_rng(0)
    # float32-exact inputs in [-3, 3] and special points, where every operator is exercised
    # inside and outside its real domain (log, sqrt, acos of negatives give NaN in both).
    X = np.concatenate([rng.uniform(-3, 3, (500, 3)), [[0.0, 1.0, -1.0], [0.5, -0.5, 2.0], [1e-3, 3.0, -3.0]]])
    X = X.astype(np.float32).astype(np.float64)
    ds = pyoperon.Dataset(np.asfortranarray(X))
    variables = sorted(ds.Variables, key=lambda v: v.Index)
    leaves = []
    for k in range(arity):
        leaf = pyoperon.Node.Variable(weights[k])
        leaf.HashValue = variables[k].Hash
        leaves.append(leaf)
    parent = pyoperon.Node(getattr(pyoperon.NodeType, name))
    parent.Arity = arity
    tree = pyoperon.Tree([*reversed(leaves), parent]).UpdateNodes()
    reference = pyoperon.Evaluate(pyoperon.DispatchTable(), tree, ds, pyoperon.Range(0, len(X))).reshape(-1)
    return tree, {v.Hash: v.Name for v in variables}, X, reference.astype(np.float64)


@pytest.mark.parametrize("name, arity", [*((n, 1) for n in UNARY), *((n, 2) for n in BINARY),
                                         # Operon's one-child forms (-a, 1/a, a) and n-ary forms
                                         ("Sub", 1), ("Div", 1), ("Add", 1), ("Mul", 1),
                                         ("Add", 3), ("Sub", 3), ("Mul", 3), ("Div", 3)])
def test_every_operon_operator_matches_operon_itself(name, arity):
    tree, variables, X, reference = _operon_case(name, arity)
    got = _evaluate(tree_expression(tree, variables, 3), torch.tensor(X)).numpy()
    assert np.isfinite(reference).sum() > len(X) // 5  # the case really exercises the operator
    np.testing.assert_array_equal(np.isnan(got), np.isnan(reference))
    finite = np.isfinite(reference)
    np.testing.assert_allclose(got[finite], reference[finite], rtol=2e-5, atol=2e-5)


@settings(max_examples=150, deadline=None)
@given(random_trees(), st.lists(st.floats(-3, 3), min_size=3, max_size=3))
def test_torch_matches_sympy(nodes, point):
    e = Expression(tuple(nodes), 3)
    got = float(_evaluate(e, torch.tensor([point], dtype=torch.float64))[0])
    symbols = sympy.symbols("x0 x1 x2")
    try:
        ref = complex(to_sympy(e, symbols).subs(dict(zip(symbols, point))).evalf())
    except (TypeError, ZeroDivisionError, ValueError):
        return  # sympy leaves zoo/nan unevaluable; torch then returns inf/nan, which the guard handles
    if not np.isfinite(got) or abs(ref.imag) > 1e-9 or not np.isfinite(ref.real):
        return  # outside the real domain (e.g. log of a negative)
    assert got == pytest.approx(ref.real, rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_a_fitted_operon_model_matches_its_predict(seed, dtype):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-2, 2, (300, 3))
    y = np.cos(2 * X[:, 0]) * np.exp(np.abs(X[:, 1]) / 3) + X[:, 2] / (X[:, 0] + 3)
    est = OperonRegressor(allowed_symbols="add,sub,mul,div,aq,pow,constant,variable,sin,cos,exp,abs,sqrt,log,tanh",
                          population_size=200, generations=40, max_evaluations=20000, optimizer_iterations=2,
                          n_threads=1, random_state=seed).fit(X, y)
    X_test = rng.uniform(-2, 2, (2000, 3))
    ref = est.predict(X_test).astype(np.float64)
    got = _evaluate(est.expression_, torch.tensor(X_test, dtype=dtype)).double().numpy()
    finite = np.isfinite(ref)
    tol = 1e-5 if dtype == torch.float64 else 1e-4
    np.testing.assert_allclose(got[finite], ref[finite], rtol=tol, atol=tol * np.abs(ref[finite]).max())


def test_gradients_with_respect_to_inputs_and_constants():
    e = Expression((("mul",), ("const", 2.0), ("sin",), ("var", 0)), 1)
    x = torch.tensor([[0.3], [1.1]], dtype=torch.float64, requires_grad=True)
    c = torch.tensor(e.constants, dtype=torch.float64, requires_grad=True)
    compile_expression(e, 0)(x, c).sum().backward()
    torch.testing.assert_close(x.grad[:, 0], 2.0 * torch.cos(x.detach()[:, 0]))
    torch.testing.assert_close(c.grad, torch.sin(x.detach()[:, 0]).sum().reshape(1))


@settings(max_examples=40, deadline=None)
@given(st.lists(random_trees(depth=3), min_size=6, max_size=6), st.sampled_from([1, 5, 333]),
       st.sampled_from([torch.float32, torch.float64]))
def test_traced_members_match_their_closures(trees, batch, dtype):
    evaluator = TracedEvaluator([[Expression(tuple(t), 3) for t in trees[i:i + 2]] for i in (0, 2, 4)])
    x = torch.randn(batch, 3, dtype=dtype)
    c = torch.tensor(evaluator.initial_constants, dtype=torch.float64)
    for m in range(3):
        torch.testing.assert_close(evaluator.member(m, x, c), evaluator.untraced(m, x, c), equal_nan=True)


special = st.sampled_from([0.0, -0.0, 1e-30, -1e-30, 1e30, -1e30, 88.0, 710.0, -1.0, 1.0, np.pi / 2])
rows = st.lists(st.lists(st.one_of(special, st.floats(-1e3, 1e3)), min_size=3, max_size=3), min_size=1, max_size=8)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(random_trees(depth=5), min_size=4, max_size=4), rows,
       st.sampled_from([None, "random_model", "fixed_model", "expectation"]))
def test_the_guard_replaces_exactly_the_non_finite_values_and_clips_the_rest(trees, inputs, method):
    ens = SymbolicEnsemble(in_size=3, out_size=2, device="cpu", regressor=TINY_OPERON, ensemble_size=2,
                           propagation_method=method)
    state = ens.get_extra_state()
    state["members"] = [[list(map(list, t)) for t in trees[:2]], [list(map(list, t)) for t in trees[2:]]]
    low, high, fallback = np.array([-50.0, -5.0]), np.array([50.0, 7.0]), np.array([1.5, -2.0])
    state["output_low"], state["output_high"], state["output_fallback"] = low.tolist(), high.tolist(), fallback.tolist()
    state["elite_models"] = [1, 0]
    ens.set_extra_state(state)
    x = torch.tensor(inputs, dtype=torch.float64)
    # The unguarded members through their closures, then the guard's rule written out here.
    raw = torch.stack([ens._evaluator.untraced(m, x, ens.constants) for m in (1, 0)]).detach().numpy()
    positions = torch.arange(len(x)) % 2
    if method == "random_model":  # the positions forward() draws from the same generator state
        positions = ens.sample_propagation_indices(len(x), torch.Generator().manual_seed(0))
    if method is None:
        raw = raw[[1, 0]]
    elif method == "expectation":
        raw = raw.mean(axis=0)
    else:
        raw = raw[positions.numpy(), np.arange(len(x))]
    expected = np.clip(np.where(np.isfinite(raw), raw, fallback), low, high)
    ens.guard.nonfinite_outputs.zero_()
    out = ens.forward(x, rng=torch.Generator().manual_seed(0), propagation_indices=positions)[0].detach()
    np.testing.assert_allclose(out.numpy(), expected, rtol=1e-12, atol=0)
    assert int(ens.guard.nonfinite_outputs) == int((~np.isfinite(raw)).sum())
