"""Expressions as equations: sympy both ways, the compact canonical form, and what is pruned."""
import numpy as np
import pytest
import sympy
import torch
from hypothesis import HealthCheck, example, given, settings

from conftest import random_trees
from mbrl_symbolic.algebra import from_sympy, simplified, size, to_sympy
from mbrl_symbolic.evaluation import compile_expression
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.fitting import compact, without_negligible_constants
from mbrl_symbolic.parsing import parse

X = sympy.symbols("x0:3")


def _values(e: Expression, rows: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return compile_expression(e, 0)(torch.tensor(rows), torch.tensor(e.constants, dtype=torch.float64)).numpy()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_trees(depth=4))
@example([("ceil",), ("square",), ("const", 9.435337165082605e-231)])  # exact, 1; in doubles, 0 (underflow)
def test_the_canonical_form_has_the_same_values_and_never_more_nodes(nodes):
    e = Expression(tuple(nodes), 3)
    s = simplified(e)
    assert len(s.nodes) <= len(e.nodes)
    rows = np.random.default_rng(0).uniform(-2, 2, (50, 3))
    with np.errstate(all="ignore"):
        before, after = _values(e, rows), _values(s, rows)
    both = np.isfinite(before) & np.isfinite(after)
    # sympy's rewrites hold over the complex numbers; on real rows where both are defined they agree
    np.testing.assert_allclose(after[both], before[both], rtol=1e-6, atol=1e-9 * (1 + np.abs(before[both]).max(initial=0)))


@pytest.mark.parametrize("text, nodes", [
    ("x0**2", [("square",), ("var", 0)]),
    ("x0**3", [("mul",), ("var", 0), ("square",), ("var", 0)]),
    ("1/x0", [("div",), ("const", 1.0), ("var", 0)]),
    ("sqrt(x0)", [("sqrt",), ("var", 0)]),
    ("x0**1.5", [("pow",), ("var", 0), ("const", 1.5)]),
    ("-x1", [("neg",), ("var", 1)]),
    ("x1/sqrt(4*x2**2 + 1)", [("aq",), ("var", 1), ("mul",), ("const", 2.0), ("var", 2)]),
    ("sign(x0)*Abs(x0)**(1/3)", [("cbrt",), ("var", 0)]),
    ("Max(x0, x1)", [("fmax",), ("var", 0), ("var", 1)]),
])
def test_sympy_forms_become_operators(text, nodes):
    assert list(from_sympy(sympy.sympify(text, locals=dict(zip(["x0", "x1", "x2"], X))), X).nodes) == nodes


def test_a_standardised_input_folds_into_one_coefficient_and_an_intercept():
    # 0.5 * ((x0 - 0.1) / 0.25): what Operon's weight on a standardised input looks like once folded
    e = Expression((("mul",), ("const", 0.5), ("mul",), ("const", 4.0), ("sub",), ("var", 0), ("const", 0.1)), 3)
    s = simplified(e)
    assert to_sympy(s, X) == 2.0 * X[0] - 0.2 and len(s.nodes) == size(s) == 5 < len(e.nodes)


def test_terms_below_the_search_resolution_are_pruned():
    rows = np.random.default_rng(1).uniform(-1, 1, (40, 3))
    # x0 + 0.02 x1 + 1e-10: the intercept a float32 search leaves next to an exact law
    e = Expression((("add",), ("add",), ("var", 0), ("mul",), ("const", 0.02), ("var", 1), ("const", 1e-10)), 3)
    assert to_sympy(compact(e, rows, scale=0.5), X) == X[0] + 0.02 * X[1]
    kept = Expression((("add",), ("var", 0), ("const", 1e-3)), 3)  # 1e-3 is not negligible at scale 0.5
    assert to_sympy(compact(kept, rows, scale=0.5), X) == X[0] + 1e-3


@pytest.mark.parametrize("fitted, law, constants", [
    # the leftovers of a refit next to the toy's reward law: dropped, the law's three constants stay
    ("-1.0*exp(3.6e-8*s + abs(0.3333*s - 2.8e-8))*sin(6.283*s - 1.571) + 5.7e-9",
     "-exp(abs(s/3))*sin(6.283185307179586*s - 1.5707963267948966)", 3),
    # a small constant that the rows resolve: kept
    ("s + 1e-5", "s + 1e-5", 1),
])
def test_constants_the_rows_cannot_tell_from_zero_are_dropped(fitted, law, constants):
    rows = np.random.default_rng(2).uniform(-4, 4, (300, 1))
    target = _values(parse(law, ["s"]), rows)
    pruned = without_negligible_constants(parse(fitted, ["s"]), rows, target)
    assert len(pruned.constants) == constants
    np.testing.assert_allclose(_values(pruned, rows), target, rtol=0, atol=1e-9 * np.abs(target).max())


@pytest.mark.parametrize("exponent, nodes", [
    (2.0, [("square",), ("var", 0)]),
    (3.0, [("mul",), ("var", 0), ("square",), ("var", 0)]),
    (0.5, [("sqrt",), ("var", 0)]),
    (-1.0, [("div",), ("const", 1.0), ("var", 0)]),
    (-0.5, [("div",), ("const", 1.0), ("sqrt",), ("var", 0)]),
    (1.0, [("var", 0)]),
    (2.5, [("pow",), ("var", 0), ("const", 2.5)]),
])
def test_float_exponents_with_an_operator_form_are_read_as_exact_ones(exponent, nodes):
    # sympy keeps x**2.0 (Float(2.0) == 2 is False): a pow whose exponent a refit would move off 2
    assert list(from_sympy(sympy.Pow(X[0], sympy.Float(exponent)), X).nodes) == nodes


def test_a_constant_integer_exponent_becomes_an_operator_in_the_canonical_form():
    e = Expression((("pow",), ("var", 0), ("add",), ("const", 1.0), ("const", 1.0)), 3)  # x0 ** (1 + 1)
    assert simplified(e).nodes == (("square",), ("var", 0))
