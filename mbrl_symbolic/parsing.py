"""Equations a researcher writes, read safely into an :class:`Expression`.

The text is parsed with Python's own parser (``ast``, nothing is evaluated) and only a whitelist
becomes nodes: numbers, the given variable names, ``+ - * / **``, unary minus, and calls of the
functions in :data:`FUNCTIONS`. Anything else (attribute access, subscripts, lambdas, keywords,
comparisons, names that are not variables...) is refused with a message naming it. A power with a
number as exponent is written as sympy forms are (:data:`~mbrl_symbolic.expression.POWERS`:
``x**3`` is ``x * square(x)``, ``x**-0.5`` is ``1 / sqrt(x)``), so that no refit moves an integer
exponent.
"""
import ast
import math
from typing import Dict, List, Sequence

from mbrl_symbolic.expression import BASE, MAX_DEPTH, MAX_NODES, POWERS, Expression, ExpressionError, Node

FUNCTIONS: Dict[str, str] = {
    "sin": "sin", "cos": "cos", "tan": "tan", "asin": "asin", "acos": "acos", "atan": "atan", "sinh": "sinh",
    "cosh": "cosh", "tanh": "tanh", "exp": "exp", "log": "log", "log1p": "log1p", "sqrt": "sqrt", "abs": "abs",
    "cbrt": "cbrt", "square": "square", "floor": "floor", "ceil": "ceil", "aq": "aq", "min": "fmin", "max": "fmax",
}
CONSTANTS = {"pi": math.pi, "e": math.e}
MAX_TEXT = 10_000
MAX_EXPONENT = 64.0  # a literal power beyond this is a typo or an attack (2**10**10), not physics


class ParseError(ExpressionError):
    """An equation that cannot be read; the message names what was refused."""


def parse(text: str, names: Sequence[str]) -> Expression:
    """The expression of ``text`` over inputs named ``names`` (input ``j`` is ``names[j]``).

    Raises:
        ParseError: for anything outside the whitelist, unknown names, non-finite or huge numbers,
            and texts too long or too deep.
    """
    if not isinstance(text, str) or not text.strip():
        raise ParseError(f"an equation must be a non-empty string, got {text!r}")
    if len(text) > MAX_TEXT:
        raise ParseError(f"an equation may have at most {MAX_TEXT} characters, this one has {len(text)}")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError) as e:
        raise ParseError(f"{text!r} is not an equation: {e}") from None
    index = {name: j for j, name in enumerate(names)}
    nodes: List[Node] = []

    def emit(node: ast.AST, depth: int) -> None:
        if depth > MAX_DEPTH or len(nodes) > MAX_NODES:
            raise ParseError(f"{text[:60]!r} is too large or too deeply nested")
        if isinstance(node, ast.Constant) and type(node.value) in (int, float):
            value = float(node.value)
            if not math.isfinite(value) or abs(value) > 1e300:
                raise ParseError(f"{node.value!r} is not a finite number")
            nodes.append(("const", value))
        elif isinstance(node, ast.Name):
            if node.id in index:
                nodes.append(("var", index[node.id]))
            elif node.id in CONSTANTS:
                nodes.append(("const", CONSTANTS[node.id]))
            else:
                raise ParseError(f"unknown name {node.id!r}; the variables are {', '.join(names)}"
                                 f" and the constants {', '.join(CONSTANTS)}")
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            if isinstance(node.op, ast.USub):
                nodes.append(("neg",))
            emit(node.operand, depth + 1)
        elif isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)):
            if isinstance(node.op, ast.Pow):
                exponent = _literal(node.right)
                if exponent is not None and abs(exponent) > MAX_EXPONENT:
                    raise ParseError(f"the power {exponent:g} in {text[:60]!r} is beyond +-{MAX_EXPONENT:g}")
                if exponent is not None:  # a number: its operator form, as from_sympy writes it, else one constant
                    for part in POWERS.get(exponent, (("pow",), BASE, ("const", exponent))):
                        emit(node.left, depth + 1) if part == BASE else nodes.append(part)
                    return
            op = {ast.Add: "add", ast.Sub: "sub", ast.Mult: "mul", ast.Div: "div", ast.Pow: "pow"}[type(node.op)]
            nodes.append((op,))
            emit(node.left, depth + 1)
            emit(node.right, depth + 1)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in FUNCTIONS:
            op = FUNCTIONS[node.func.id]
            arity = 2 if op in ("aq", "fmin", "fmax") else 1
            if node.keywords or len(node.args) != arity or any(isinstance(a, ast.Starred) for a in node.args):
                raise ParseError(f"{node.func.id}() takes {arity} plain argument(s)")
            nodes.append((op,))
            for argument in node.args:
                emit(argument, depth + 1)
        else:
            raise ParseError(f"{_shown(node)} is not allowed in an equation: only numbers, the variables, "
                             f"+ - * / **, and {', '.join(sorted(FUNCTIONS))}(...)")

    try:
        emit(tree.body, 0)
    except RecursionError:
        raise ParseError(f"{text[:60]!r} is too deeply nested") from None
    try:
        return Expression(tuple(nodes), len(names))
    except ExpressionError as e:
        raise ParseError(str(e)) from None


def _shown(node: ast.AST) -> str:
    """The refused part, as the user wrote it (its node type if that cannot be printed)."""
    try:
        return repr(ast.unparse(node)[:60])
    except (RecursionError, ValueError):
        return f"a {type(node).__name__} expression"


def _literal(node: ast.AST):
    """The value of a numeric literal, possibly signed (``-3``), else None."""
    sign = 1.0
    while isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        sign = -sign if isinstance(node.op, ast.USub) else sign
        node = node.operand
    if isinstance(node, ast.Constant) and type(node.value) in (int, float):
        return sign * float(node.value)
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):  # a ** b ** c: check the tower
        inner = [_literal(node.left), _literal(node.right)]
        if None not in inner:
            return math.inf if abs(inner[1]) > MAX_EXPONENT else sign * inner[0] ** inner[1] if inner[0] > 0 else None
    return None
