"""One learned equation as a data structure: validated, serialisable and transformable.

An :class:`Expression` is a tree stored as a list of nodes in prefix order. A node is
``("var", j)`` (input column ``j``), ``("const", c)`` (a float) or ``(op,)`` with ``op`` one of
:data:`OPERATORS`. This list is also the file format: it is read back by
:meth:`Expression.from_json`, which checks every node and never evaluates a string.

The module depends on nothing but the standard library: evaluation in torch and C lives in
:mod:`mbrl_symbolic.evaluation`, the sympy form in :mod:`mbrl_symbolic.algebra`; all of them are
folds of the tree (:meth:`Expression.fold`). Operator semantics follow Operon's (the default
regressor), so that compiled expressions reproduce ``pyoperon``'s own predictions.
"""
import math
from dataclasses import dataclass
from typing import Callable, Dict, List, Sequence, Tuple, TypeVar, Union

Node = Tuple[Union[str, int, float], ...]
T = TypeVar("T")

UNARY = ("neg", "abs", "acos", "asin", "atan", "cbrt", "ceil", "cos", "cosh", "exp", "floor", "log", "logabs",
         "log1p", "sin", "sinh", "sqrt", "sqrtabs", "square", "tan", "tanh")
# ``aq`` is the analytic quotient a / sqrt(1 + b^2); ``powabs`` is |a|^b.
BINARY = ("add", "sub", "mul", "div", "aq", "pow", "powabs", "fmin", "fmax")

ARITY: Dict[str, int] = {**{op: 1 for op in UNARY}, **{op: 2 for op in BINARY}, "var": 0, "const": 0}
OPERATORS = tuple(sorted(set(ARITY) - {"var", "const"}))
# Far above any useful equation; they bound the work (and the recursion) a hostile file can cause.
MAX_NODES = 10_000
MAX_DEPTH = 200

# Integer and half-integer powers as operators, so that no exponent is a constant that a refit
# could move off an integer (a negative base would then give NaN). Exponent -> the nodes of
# ``base ** exponent``, with BASE where the base's nodes go; both readers of equations (sympy
# forms and written text) use it.
BASE: Node = ("base",)
POWERS: Dict[float, Tuple[Node, ...]] = {
    1.0: (BASE,),
    2.0: (("square",), BASE),
    3.0: (("mul",), BASE, ("square",), BASE),
    4.0: (("square",), ("square",), BASE),
    0.5: (("sqrt",), BASE),
}
POWERS.update({-exponent: (("div",), ("const", 1.0), *form) for exponent, form in POWERS.items()})


class ExpressionError(ValueError):
    """Raised for a malformed expression (unknown operator, bad index, non-finite constant...)."""


@dataclass(frozen=True)
class Expression:
    """A scalar function of ``n_inputs`` variables, as prefix-ordered nodes.

    Args:
        nodes (sequence of tuples): the tree in prefix order, see the module docstring.
        n_inputs (int): number of input columns; every ``("var", j)`` has ``0 <= j < n_inputs``.
    """

    nodes: Tuple[Node, ...]
    n_inputs: int

    def __post_init__(self):
        _validate(self.nodes, self.n_inputs)

    # ------------------------------------------------------------------ construction
    @staticmethod
    def constant(value: float, n_inputs: int) -> "Expression":
        return Expression((("const", float(value)),), n_inputs)

    @staticmethod
    def from_json(obj: object, n_inputs: int) -> "Expression":
        """Builds an expression from :meth:`to_json` output, checking every node."""
        if not isinstance(obj, list):
            raise ExpressionError(f"an expression must be a list of nodes, got {type(obj).__name__}")
        nodes = []
        for i, item in enumerate(obj):
            if not isinstance(item, list) or not item or not isinstance(item[0], str):
                raise ExpressionError(f"node {i} must be a list starting with an operator name")
            nodes.append(tuple(item))
        return Expression(tuple(nodes), n_inputs)

    def to_json(self) -> List[list]:
        return [list(node) for node in self.nodes]

    # ------------------------------------------------------------------ transformations
    def substitute_inputs(self, replacements: Sequence["Expression"]) -> "Expression":
        """Replaces each ``("var", j)`` by the tree ``replacements[j]`` (all of one input size)."""
        n_inputs = replacements[0].n_inputs
        nodes: List[Node] = []
        for node in self.nodes:
            nodes.extend(replacements[node[1]].nodes if node[0] == "var" else (node,))
        return Expression(tuple(nodes), n_inputs)

    def affine(self, scale: float, offset: float) -> "Expression":
        """Returns ``offset + scale * self``."""
        nodes = (("add",), ("const", float(offset)), ("mul",), ("const", float(scale)))
        return Expression(nodes + self.nodes, self.n_inputs)

    def subtree(self, start: int) -> "Expression":
        """The sub-tree whose root is node ``start``."""
        end, open_slots = start, 1
        while open_slots:
            open_slots += ARITY[self.nodes[end][0]] - 1
            end += 1
        return Expression(self.nodes[start:end], self.n_inputs)

    def denominators(self) -> List["Expression"]:
        """The divisor of every ``div`` node, outermost first."""
        out = []
        for i, node in enumerate(self.nodes):
            if node[0] == "div":
                numerator = self.subtree(i + 1)
                out.append(self.subtree(i + 1 + len(numerator.nodes)))
        return out

    @property
    def constants(self) -> List[float]:
        """The constants' values in prefix order."""
        return [float(node[1]) for node in self.nodes if node[0] == "const"]

    def with_constants(self, values: Sequence[float]) -> "Expression":
        """``self`` with its constants, in prefix order, replaced by ``values`` (as many)."""
        values = iter(values)
        nodes = tuple(("const", float(next(values))) if n[0] == "const" else n for n in self.nodes)
        return Expression(nodes, self.n_inputs)

    # ------------------------------------------------------------------ the one walker
    def fold(self, var: Callable[[int], T], const: Callable[[int, float], T], unary: Callable[[str, T], T],
             binary: Callable[[str, T, T], T]) -> T:
        """The tree folded bottom-up into one value (a torch closure, C text, a sympy form...).

        Args:
            var: ``var(j)`` for input ``j``.
            const: ``const(k, value)`` for the ``k``-th constant in prefix order, its index in
                :attr:`constants` (the evaluators address a flat constant vector by it).
            unary: ``unary(op, a)`` for a one-operand operator, ``a`` its operand's value.
            binary: ``binary(op, a, b)`` for a two-operand operator, ``a`` the left operand's value.

        Nodes are visited last to first, so each callback runs after its operands' callbacks.
        """
        stack: List[T] = []
        k = sum(1 for node in self.nodes if node[0] == "const")
        for node in reversed(self.nodes):
            op = node[0]
            if op == "var":
                stack.append(var(int(node[1])))
            elif op == "const":
                k -= 1
                stack.append(const(k, float(node[1])))
            elif ARITY[op] == 1:
                stack.append(unary(op, stack.pop()))
            else:
                left = stack.pop()
                stack.append(binary(op, left, stack.pop()))
        return stack[0]


def _validate(nodes: Tuple[Node, ...], n_inputs: int) -> None:
    if not isinstance(n_inputs, int) or n_inputs < 1:
        raise ExpressionError(f"n_inputs must be a positive int, got {n_inputs!r}")
    if not nodes:
        raise ExpressionError("an expression needs at least one node")
    if len(nodes) > MAX_NODES:
        raise ExpressionError(f"expression has {len(nodes)} nodes, more than {MAX_NODES}")
    # Prefix order is valid iff, scanning right to left, every operator finds its operands; the
    # stack holds the depth of each finished subtree.
    stack: List[int] = []
    for i in range(len(nodes) - 1, -1, -1):
        node = nodes[i]
        op = node[0]
        if op not in ARITY:
            raise ExpressionError(
                f"node {i}: unknown operator {op!r}; known operators: {', '.join(OPERATORS)}"
            )
        if op == "var":
            index = node[1] if len(node) == 2 else None
            if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < n_inputs:
                raise ExpressionError(f"node {i}: variable index must be an int in [0, {n_inputs})")
        elif op == "const":
            value = node[1] if len(node) == 2 else None
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ExpressionError(f"node {i}: a constant must be one finite number")
        elif len(node) != 1:
            raise ExpressionError(f"node {i}: operator {op!r} takes no value")
        arity = ARITY[op]
        if len(stack) < arity:
            raise ExpressionError(f"node {i}: operator {op!r} lacks operands")
        depth = 1 + max((stack.pop() for _ in range(arity)), default=0)
        if depth > MAX_DEPTH:
            raise ExpressionError(f"expression is deeper than {MAX_DEPTH} levels")
        stack.append(depth)
    if len(stack) != 1:
        raise ExpressionError(f"nodes form {len(stack)} trees, not one")
