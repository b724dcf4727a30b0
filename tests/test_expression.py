"""Expressions as data: the file format's validation, the transformations, and a pure import."""
import json
import subprocess
import sys

import pytest

from mbrl_symbolic.expression import MAX_DEPTH, Expression, ExpressionError


def _value(e: Expression, point):
    """Evaluates ``e`` with plain Python floats (add/mul/sub/div only), an oracle independent of torch."""
    stack = []
    for node in reversed(e.nodes):
        if node[0] == "var":
            stack.append(point[node[1]])
        elif node[0] == "const":
            stack.append(node[1])
        else:
            a, b = stack.pop(), stack.pop()
            stack.append({"add": a + b, "sub": a - b, "mul": a * b, "div": a / b}[node[0]])
    return stack[0]


def test_json_round_trip():
    e = Expression((("add",), ("mul",), ("const", 0.5), ("var", 0), ("div",), ("var", 1), ("const", 2.0)), 2)
    again = Expression.from_json(json.loads(json.dumps(e.to_json())), 2)
    assert again == e and again.constants == [0.5, 2.0]


def test_substitute_affine_and_constants():
    e = Expression((("sub",), ("var", 0), ("mul",), ("const", 3.0), ("var", 1)), 2)  # x0 - 3 x1
    # x0 -> (x1 + 1), x1 -> (x0 / 2), over two inputs
    replaced = e.substitute_inputs([Expression((("add",), ("var", 1), ("const", 1.0)), 2),
                                    Expression((("div",), ("var", 0), ("const", 2.0)), 2)])
    for point in [(0.3, -1.2), (4.0, 2.5)]:
        assert _value(replaced, point) == pytest.approx((point[1] + 1) - 3 * point[0] / 2)
        assert _value(e.affine(2.0, -1.0), point) == pytest.approx(-1 + 2 * (point[0] - 3 * point[1]))
    assert _value(e.with_constants([5.0]), (1.0, 1.0)) == pytest.approx(1 - 5)


@pytest.mark.parametrize("nodes, message", [
    ([["frobnicate"], ["var", 0]], "unknown operator 'frobnicate'"),
    ([["__import__"], ["var", 0]], "unknown operator"),
    ([["var", 3]], r"variable index must be an int in \[0, 2\)"),
    ([["var", "0"]], "variable index"),
    ([["var", True]], "variable index"),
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
    with pytest.raises(ExpressionError, match="deeper than"):
        Expression.from_json([["sin"]] * (MAX_DEPTH + 1) + [["var", 0]], 1)


def test_the_expression_module_imports_without_mbrl_gymnasium_or_torch():
    code = ("import sys, mbrl_symbolic.expression; "
            "print(sorted(m for m in ('mbrl', 'gymnasium', 'torch', 'sympy', 'hydra') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_subtrees_and_denominators():
    # x0 / (x1 - 2) + 1 / x0
    e = Expression((("add",), ("div",), ("var", 0), ("sub",), ("var", 1), ("const", 2.0), ("div",), ("const", 1.0),
                    ("var", 0)), 2)
    assert e.subtree(1).nodes == (("div",), ("var", 0), ("sub",), ("var", 1), ("const", 2.0))
    assert [d.nodes for d in e.denominators()] == [(("sub",), ("var", 1), ("const", 2.0)), (("var", 0),)]


def test_the_fold_sees_each_constant_with_its_index_in_prefix_order():
    # 2.0 * x0 - (0.5 + x1): constants 2.0 (index 0) and 0.5 (index 1)
    e = Expression((("sub",), ("mul",), ("const", 2.0), ("var", 0), ("add",), ("const", 0.5), ("var", 1)), 2)
    text = e.fold(var=lambda j: f"x{j}", const=lambda k, value: f"c{k}={value:g}",
                  unary=lambda op, a: f"{op}({a})", binary=lambda op, a, b: f"{op}({a}, {b})")
    assert text == "sub(mul(c0=2, x0), add(c1=0.5, x1))"
    assert e.fold(var=lambda j: [("var", j)], const=lambda k, value: [("const", value)],
                  unary=lambda op, a: [(op,)] + a, binary=lambda op, a, b: [(op,)] + a + b) == list(e.nodes)


def test_loading_a_model_file_imports_no_regressor_library(tmp_path):
    from mbrl_symbolic import persistence
    from mbrl_symbolic.front import FrontEntry

    e = Expression((("mul",), ("const", 0.5), ("var", 0)), 2)
    state = persistence.ModelState([[e]], [0], [-1.0], [1.0], [0.0], 1, "rows", [[[FrontEntry(e, 3, 0.1)]]],
                                   [[0.1]], [])
    path = tmp_path / persistence.MODEL_FNAME
    path.write_text(json.dumps(persistence.to_document(state, 2, 1)))
    code = ("import pathlib, sys; from mbrl_symbolic import persistence; "
            f"state = persistence.from_document(persistence.read_document(pathlib.Path({str(path)!r})), 2, 1, 1); "
            "print(state.fronts[0][0][0].size, sorted(m for m in ('pyoperon', 'pysindy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "3 []"
