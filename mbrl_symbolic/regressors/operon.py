"""Operon through ``pyoperon``: the estimator with an ``expression_``, and the tree reader."""
import re
from typing import Dict, List

import pyoperon.sklearn

from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.expression import ARITY, Expression, ExpressionError, Node

# Operon's symbol names for `allowed_symbols`: its operators that have a torch translation.
SYMBOLS = frozenset(set(ARITY) - {"var", "const", "neg"} | {"constant", "variable"})
# pyoperon 0.6.2 names its min and max node types the other way round: NodeType.Fmin evaluates
# (and prints as) the maximum. Node types are read by what Operon computes for them.
_COMPUTES = {"fmin": "fmax", "fmax": "fmin"}


class OperonRegressor(pyoperon.sklearn.SymbolicRegressor):
    """``pyoperon.sklearn.SymbolicRegressor`` (same parameters), which after :meth:`fit` also
    exposes ``expression_``, its selected model as an :class:`Expression` over the columns of ``X``.
    """

    def fit(self, X, y) -> "OperonRegressor":
        super().fit(X, y)
        self.expression_ = tree_expression(self.model_, self.variables_, self.n_features_in_)
        return self

    def check_params(self) -> None:
        """Raises :class:`ConfigError` for unknown symbols and non-positive budgets."""
        symbols = [s.strip() for s in str(self.allowed_symbols).split(",")]
        unknown = [s for s in symbols if s not in SYMBOLS]
        if unknown:
            raise ConfigError(
                f"dynamics_model.regressor.allowed_symbols: unknown symbol(s) {', '.join(map(repr, unknown))}; "
                f"valid symbols: {', '.join(sorted(SYMBOLS))}.")
        for key, low in (("population_size", 1), ("generations", 1), ("max_evaluations", 1), ("n_threads", 1),
                         ("max_time", 0), ("optimizer_iterations", 0)):
            value = getattr(self, key)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < low):
                kind = "a positive" if low else "a non-negative"
                raise ConfigError(f"dynamics_model.regressor.{key} must be {kind} integer, got {value!r}.")


def tree_expression(tree, variables: Dict[int, str], n_inputs: int) -> Expression:
    """Converts an Operon tree (postfix nodes, the first child just left of its parent, weighted
    variable leaves) into a prefix :class:`Expression`. ``variables`` maps a variable's hash to
    its dataset name, ``X1`` for column 0 and so on, as ``SymbolicRegressor.variables_`` does."""
    nodes = list(tree.Nodes)
    column = {h: int(re.fullmatch(r"X(\d+)", name).group(1)) - 1 for h, name in variables.items()}

    def convert(i: int) -> List[Node]:
        node = nodes[i]
        name = node.Type.name.lower()
        name = _COMPUTES.get(name, name)
        if name == "variable":
            leaf: List[Node] = [("var", column[node.HashValue])]
            return leaf if node.Value == 1.0 else [("mul",), ("const", float(node.Value))] + leaf
        if name == "constant":
            return [("const", float(node.Value))]
        if name not in ARITY:
            raise ExpressionError(f"Operon node type {node.Type} has no torch translation")
        children, j = [], i - 1
        for _ in range(node.Arity):
            children.append(convert(j))
            j -= nodes[j].Length + 1
        if ARITY[name] == 1:
            return [(name,)] + children[0]
        if len(children) == 1:  # Operon's one-child forms: -a and 1/a
            return {"sub": [("neg",)], "div": [("div",), ("const", 1.0)]}.get(name, []) + children[0]
        out = children[0]
        for child in children[1:]:  # n-ary nodes fold left: ((a op b) op c)
            out = [(name,)] + out + child
        return out

    return Expression(tuple(convert(len(nodes) - 1)), n_inputs)
