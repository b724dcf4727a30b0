"""Reads a fitted ``pyoperon.sklearn.SymbolicRegressor`` into an :class:`Expression`."""
import re
from typing import List

from mbrl_symbolic.models.expression import ARITY, Expression, ExpressionError, Node


def is_operon(estimator: object) -> bool:
    return type(estimator).__module__.startswith("pyoperon")


def expression_from_operon(estimator, n_inputs: int) -> Expression:
    """Converts ``estimator.model_`` (postfix nodes, first child left of its parent, weighted
    variable leaves) into a prefix :class:`Expression` over the columns of the training ``X``."""
    nodes = list(estimator.model_.Nodes)
    column = {h: int(re.fullmatch(r"X(\d+)", name).group(1)) - 1 for h, name in estimator.variables_.items()}

    def convert(i: int) -> List[Node]:
        node = nodes[i]
        name = node.Type.name.lower()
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
        if len(children) == 1:  # Operon's unary forms of n-ary operators
            return {"sub": [("neg",)], "div": [("div",), ("const", 1.0)]}.get(name, []) + children[0]
        out = children[0]
        for child in children[1:]:  # n-ary nodes fold left: ((a op b) op c)
            out = [(name,)] + out + child
        return out

    return Expression(tuple(convert(len(nodes) - 1)), n_inputs)
