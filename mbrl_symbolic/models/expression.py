"""One learned equation as a data structure: validated, serialisable, evaluable in torch and sympy.

An :class:`Expression` is a tree stored as a list of nodes in prefix order. A node is
``("var", j)`` (input column ``j``), ``("const", c)`` (a float) or ``(op,)`` with ``op`` one of
:data:`OPERATORS`. This list is also the file format: it is read back by
:meth:`Expression.from_json`, which checks every node and never evaluates a string.
"""
import math
from dataclasses import dataclass
from typing import Callable, Dict, List, Sequence, Tuple, Union

import sympy
import torch

Node = Tuple[Union[str, int, float], ...]

# Semantics follow Operon's (the default backend), so that compiled expressions reproduce
# `pyoperon.sklearn.SymbolicRegressor.predict`.
_TORCH_UNARY: Dict[str, Callable[[torch.Tensor], torch.Tensor]] = {
    "neg": torch.neg,
    "abs": torch.abs,
    "acos": torch.acos,
    "asin": torch.asin,
    "atan": torch.atan,
    "cbrt": lambda a: torch.sign(a) * torch.abs(a).pow(1.0 / 3.0),
    "ceil": torch.ceil,
    "cos": torch.cos,
    "cosh": torch.cosh,
    "exp": torch.exp,
    "floor": torch.floor,
    "log": torch.log,
    "logabs": lambda a: torch.log(torch.abs(a)),
    "log1p": torch.log1p,
    "sin": torch.sin,
    "sinh": torch.sinh,
    "sqrt": torch.sqrt,
    "sqrtabs": lambda a: torch.sqrt(torch.abs(a)),
    "square": torch.square,
    "tan": torch.tan,
    "tanh": torch.tanh,
}
_TORCH_BINARY: Dict[str, Callable[[torch.Tensor, torch.Tensor], torch.Tensor]] = {
    "add": torch.add,
    "sub": torch.sub,
    "mul": torch.mul,
    "div": torch.div,
    "aq": lambda a, b: a / torch.sqrt(1.0 + b * b),
    "pow": torch.pow,
    "powabs": lambda a, b: torch.pow(torch.abs(a), b),
    "fmin": torch.fmin,
    "fmax": torch.fmax,
}
_SYMPY_UNARY: Dict[str, Callable[[sympy.Expr], sympy.Expr]] = {
    "neg": lambda a: -a,
    "abs": sympy.Abs,
    "acos": sympy.acos,
    "asin": sympy.asin,
    "atan": sympy.atan,
    "cbrt": lambda a: sympy.sign(a) * sympy.Abs(a) ** sympy.Rational(1, 3),
    "ceil": sympy.ceiling,
    "cos": sympy.cos,
    "cosh": sympy.cosh,
    "exp": sympy.exp,
    "floor": sympy.floor,
    "log": sympy.log,
    "logabs": lambda a: sympy.log(sympy.Abs(a)),
    "log1p": lambda a: sympy.log(1 + a),
    "sin": sympy.sin,
    "sinh": sympy.sinh,
    "sqrt": sympy.sqrt,
    "sqrtabs": lambda a: sympy.sqrt(sympy.Abs(a)),
    "square": lambda a: a**2,
    "tan": sympy.tan,
    "tanh": sympy.tanh,
}
_SYMPY_BINARY: Dict[str, Callable[[sympy.Expr, sympy.Expr], sympy.Expr]] = {
    "add": lambda a, b: a + b,
    "sub": lambda a, b: a - b,
    "mul": lambda a, b: a * b,
    "div": lambda a, b: a / b,
    "aq": lambda a, b: a / sympy.sqrt(1 + b**2),
    "pow": lambda a, b: a**b,
    "powabs": lambda a, b: sympy.Abs(a) ** b,
    "fmin": sympy.Min,
    "fmax": sympy.Max,
}

ARITY: Dict[str, int] = {
    **{op: 1 for op in _TORCH_UNARY},
    **{op: 2 for op in _TORCH_BINARY},
    "var": 0,
    "const": 0,
}
OPERATORS = tuple(sorted(set(ARITY) - {"var", "const"}))
# Far above any useful equation; they bound the work (and the recursion) a hostile file can cause.
MAX_NODES = 10_000
MAX_DEPTH = 200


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

    @property
    def constants(self) -> List[float]:
        return [float(node[1]) for node in self.nodes if node[0] == "const"]

    def with_constants(self, values: Sequence[float]) -> "Expression":
        values = iter(values)
        nodes = tuple(("const", float(next(values))) if n[0] == "const" else n for n in self.nodes)
        return Expression(nodes, self.n_inputs)

    # ------------------------------------------------------------------ evaluation
    def compile(self, constant_offset: int) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
        """Returns ``f(x, c)``: ``x`` of shape (B, n_inputs), ``c`` the flat constant vector in
        which this expression's constants start at ``constant_offset``; output shape (B,)."""
        stack: List[Callable] = []
        position = constant_offset + len(self.constants)
        for node in reversed(self.nodes):
            op = node[0]
            if op == "var":
                stack.append(_var_fn(int(node[1])))
            elif op == "const":
                position -= 1
                stack.append(_const_fn(position))
            elif ARITY[op] == 1:
                stack.append(_unary_fn(_TORCH_UNARY[op], stack.pop()))
            else:
                left = stack.pop()
                stack.append(_binary_fn(_TORCH_BINARY[op], left, stack.pop()))
        return stack[0]

    def to_sympy(self, symbols: Sequence[sympy.Symbol]) -> sympy.Expr:
        stack: List[sympy.Expr] = []
        for node in reversed(self.nodes):
            op = node[0]
            if op == "var":
                stack.append(symbols[int(node[1])])
            elif op == "const":
                stack.append(sympy.Float(float(node[1])))
            elif ARITY[op] == 1:
                stack.append(_SYMPY_UNARY[op](stack.pop()))
            else:
                left = stack.pop()
                stack.append(_SYMPY_BINARY[op](left, stack.pop()))
        return stack[0]


def _var_fn(j: int):
    return lambda x, c: x[:, j]


def _const_fn(k: int):
    return lambda x, c: c[k].expand(x.shape[0])


def _unary_fn(fn, a):
    return lambda x, c: fn(a(x, c))


def _binary_fn(fn, a, b):
    return lambda x, c: fn(a(x, c), b(x, c))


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
