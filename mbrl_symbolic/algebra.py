"""Expressions as sympy forms, both ways, and what fitting needs of them: the compact canonical
form (:func:`simplified`), the terms of a sum, a sum of terms, and the size a reader sees."""
import math
from typing import Callable, Dict, List, Sequence, Tuple

import sympy
from sympy.codegen.cfunctions import log1p
from sympy.polys.polyerrors import BasePolynomialError

from mbrl_symbolic.expression import BASE, BINARY, POWERS, UNARY, Expression, ExpressionError, Node

SYMPY_UNARY: Dict[str, Callable[[sympy.Expr], sympy.Expr]] = {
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
    "log1p": log1p,  # sympy's log(1 + a) would lose a tiny a
    "sin": sympy.sin,
    "sinh": sympy.sinh,
    "sqrt": sympy.sqrt,
    "sqrtabs": lambda a: sympy.sqrt(sympy.Abs(a)),
    "square": lambda a: a**2,
    "tan": sympy.tan,
    "tanh": sympy.tanh,
}
SYMPY_BINARY: Dict[str, Callable[[sympy.Expr, sympy.Expr], sympy.Expr]] = {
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
assert set(SYMPY_UNARY) == set(UNARY) and set(SYMPY_BINARY) == set(BINARY)


def to_sympy(expr: Expression, symbols: Sequence[sympy.Symbol], real: bool = False) -> sympy.Expr:
    """``expr`` with input ``j`` replaced by ``symbols[j]``. With ``real``, each constant sub-tree
    is rounded to a double as the evaluators compute it (sympy's exact ``ceil(1e-231**2)`` is 1,
    a double's is 0), and one whose value is not a finite real double (``acos(2)``, ``1/0``,
    ``exp(1000)``) raises :class:`ExpressionError`, since sympy would go on over the complex numbers
    or past the double range where torch gives NaN or inf."""

    def done(value: sympy.Expr) -> sympy.Expr:
        if not (real and value.is_number):
            return value
        if not (value.is_extended_real and value.is_finite) or not math.isfinite(float(value)):
            raise ExpressionError(f"{value} is not a finite real double")
        return sympy.Float(float(value))

    return expr.fold(var=lambda j: done(symbols[j]), const=lambda k, value: done(sympy.Float(value)),
                     unary=lambda op, a: done(SYMPY_UNARY[op](a)),
                     binary=lambda op, a, b: done(SYMPY_BINARY[op](a, b)))


_FROM_SYMPY_UNARY = {sympy.sin: "sin", sympy.cos: "cos", sympy.tan: "tan", sympy.asin: "asin", sympy.acos: "acos",
                     sympy.atan: "atan", sympy.sinh: "sinh", sympy.cosh: "cosh", sympy.tanh: "tanh", sympy.exp: "exp",
                     sympy.log: "log", sympy.Abs: "abs", sympy.ceiling: "ceil", sympy.floor: "floor", log1p: "log1p"}


def from_sympy(expr: sympy.Expr, symbols: Sequence[sympy.Symbol]) -> Expression:
    """The :class:`Expression` of a sympy expression over ``symbols`` (input ``j`` is
    ``symbols[j]``), with the same values wherever both are real. Raises :class:`ExpressionError`
    for what has no node form (an unknown function or symbol, a complex or infinite number)."""
    index = {s: j for j, s in enumerate(symbols)}
    nodes: List[Node] = []

    def chain(op: str, parts: List[Callable[[], None]]) -> None:
        nodes.extend([(op,)] * (len(parts) - 1))
        for part in parts:
            part()

    def emit(e: sympy.Expr) -> None:
        if e.is_Symbol:
            if e not in index:
                raise ExpressionError(f"unknown symbol {e}")
            nodes.append(("var", index[e]))
        elif e.is_number:
            nodes.append(("const", _real_constant(e)))
        elif isinstance(e, sympy.Add):
            chain("add", [lambda a=a: emit(a) for a in e.args])
        elif isinstance(e, sympy.Mul):
            emit_product(list(e.args))
        elif isinstance(e, sympy.Pow):
            emit_power(e.base, e.exp)
        elif e.func in _FROM_SYMPY_UNARY and len(e.args) == 1:
            nodes.append((_FROM_SYMPY_UNARY[e.func],))
            emit(e.args[0])
        elif isinstance(e, (sympy.Min, sympy.Max)):
            chain("fmin" if isinstance(e, sympy.Min) else "fmax", [lambda a=a: emit(a) for a in e.args])
        else:
            raise ExpressionError(f"{e.func} has no node form")

    def emit_product(factors: List[sympy.Expr]) -> None:
        if len(factors) > 1 and factors[0].is_number and abs(float(factors[0])) == 1.0:  # 1.0 * a is a, -1.0 * a is -a
            if factors[0] < 0:
                nodes.append(("neg",))
            return emit_product(factors[1:])
        for i, f in enumerate(factors):  # a * (1 + b^2)^(-1/2) is the analytic quotient aq(a, b)
            b = _aq_argument(f)
            if b is not None:
                rest = factors[:i] + factors[i + 1:]
                nodes.append(("aq",))
                emit_product(rest) if rest else nodes.append(("const", 1.0))
                emit(b)
                return
        for f in factors:  # sign(a) * |a|^(1/3) is cbrt(a)
            if f.func == sympy.sign:
                root = sympy.Pow(sympy.Abs(f.args[0]), sympy.Rational(1, 3))
                if root in factors:
                    rest = [g for g in factors if g is not f and g != root]
                    parts = [lambda: (nodes.append(("cbrt",)), emit(f.args[0]))] + [lambda g=g: emit(g) for g in rest]
                    return chain("mul", parts)
        if len(factors) == 1:
            return emit(factors[0])
        # a * b^-1 * c^-2 is a / (b * c^2): one division, as it is written
        below = [i for i, f in enumerate(factors) if isinstance(f, sympy.Pow) and f.exp.is_number and f.exp.is_negative]
        if below:
            above = [f for i, f in enumerate(factors) if i not in below]
            nodes.append(("div",))
            emit_product(above) if above else nodes.append(("const", 1.0))
            return emit_product([sympy.Pow(factors[i].base, -factors[i].exp) for i in below])
        chain("mul", [lambda f=f: emit(f) for f in factors])

    def emit_power(base: sympy.Expr, exponent: sympy.Expr) -> None:
        form = POWERS.get(float(exponent)) if exponent.is_Rational else None
        if form is None:
            nodes.append(("pow",))
            emit(base)
            return emit(exponent)
        if exponent < 0:  # (1 + b^2)^(-1/2) is aq(1, b)
            b = _aq_argument(sympy.Pow(base, exponent))
            if b is not None:
                nodes.extend([("aq",), ("const", 1.0)])
                return emit(b)
        for node in form:
            emit(base) if node == BASE else nodes.append(node)

    emit(_exact_powers(expr))
    return Expression(tuple(nodes), len(symbols))


def _real_constant(e: sympy.Expr) -> float:
    """A sympy number as a finite float; :class:`ExpressionError` for a complex or infinite one."""
    try:
        value = float(e)
    except TypeError as error:  # e.g. a complex constant
        raise ExpressionError(f"{e} is not a real number") from error
    if not math.isfinite(value):
        raise ExpressionError(f"{e} is not a finite number")
    return value


def _exact_powers(expr: sympy.Expr) -> sympy.Expr:
    """``expr`` with each float exponent that has an operator form (:data:`POWERS`, e.g. ``2.0``,
    ``-0.5``) made exact: sympy keeps ``x**2.0`` as it is and ``Float(2.0) == 2`` is False, so it
    would otherwise stay a ``pow`` whose exponent a refit moves off the integer."""
    return expr.replace(lambda e: e.is_Pow and e.exp.is_Float and float(e.exp) in POWERS,
                        lambda e: sympy.Pow(e.base, sympy.Rational(float(e.exp))))


def _aq_argument(factor: sympy.Expr):
    """``b`` when ``factor`` is ``(1 + b^2)^(-1/2)``, else None."""
    if not (isinstance(factor, sympy.Pow) and factor.exp == sympy.Rational(-1, 2) and isinstance(factor.base, sympy.Add)):
        return None
    if len(factor.base.args) != 2:
        return None
    one, square = sorted(factor.base.args, key=lambda t: not t.is_number)
    if not (one.is_number and float(one) == 1.0):
        return None
    scale, rest = square.as_coeff_Mul()  # c * b^2 with c > 0 is (sqrt(c) b)^2
    if isinstance(rest, sympy.Pow) and rest.exp == 2 and scale.is_number and scale > 0:
        return sympy.sqrt(scale) * rest.base
    return None


def simplified(expr: Expression) -> Expression:
    """``expr`` through sympy's canonical form: constant sub-trees folded, sums and products
    flattened, numbers distributed over sums (e.g. a standardised input ``w * (x - m) / s``
    becomes ``c * x + d``), so that the node count is the one a reader sees. Where it divides,
    as a rational function of the inputs, its normal form is tried too (:func:`_rational_form`:
    ``1.5 x / (x + 0.8)`` rather than ``-2.75 (2.57 - 0.92 x) / (7.57 x + 6.06) + 1.17``) and
    wins unless it is larger; else the canonical form's divisors are made monic (:func:`_monic_divisors`).
    Returns ``expr`` itself when no form has a node form or is smaller."""
    symbols = _real_symbols(expr.n_inputs)
    try:
        form = to_sympy(expr, symbols, real=True)
        divides = any(p.exp.is_negative for p in form.atoms(sympy.Pow) if p.exp.is_number)
        rational = divides and form.is_rational_function(*symbols)  # cancel is slow beyond polynomials
        normal = _rational_form(form, symbols) if rational else None
    except (ExpressionError, RecursionError, ArithmeticError, TypeError, ValueError):  # the last three: sympy's
        return expr
    canonical, normal = _node_form(form, symbols), None if normal is None else _node_form(normal, symbols)
    if normal is not None and (canonical is None or len(normal.nodes) <= len(canonical.nodes)):
        best = normal
    else:
        monic = _node_form(_monic_divisors(form), symbols) if divides and canonical is not None else None
        best = monic if monic is not None and len(monic.nodes) <= len(canonical.nodes) else canonical
    return best if best is not None and len(best.nodes) <= len(expr.nodes) else expr


def _node_form(form: sympy.Expr, symbols: Sequence[sympy.Symbol]):
    try:
        return from_sympy(form, symbols)
    except (ExpressionError, RecursionError, ArithmeticError, TypeError, ValueError):
        return None


def _monic_divisors(form: sympy.Expr) -> sympy.Expr:
    """``form`` with each divisor that is a sum scaled to a leading coefficient of 1, the scale moved
    into the numerator: ``(0.14 - 1.3 x) / (x + 0.8)``, not ``(6.75 - 62.4 x) / (47.2 x + 37.8)``."""

    def monic(e: sympy.Expr) -> sympy.Expr:
        factors, scale, changed = [], sympy.Integer(1), False
        for f in (e.args if e.is_Mul else (e,)):
            if f.is_Number:
                scale *= f
                continue
            if f.is_Pow and f.exp.is_Integer and f.exp < 0 and f.base.is_Add:
                lead = f.base.as_ordered_terms()[0].as_coeff_Mul()[0]
                if lead.is_Number and lead != 0 and lead != 1:
                    base = sympy.Add(*[t / lead for t in f.base.args])
                    f, scale, changed = sympy.Pow(base, f.exp), scale * lead ** f.exp, True
            factors.append(f)
        if not changed:
            return e
        sums = [i for i, f in enumerate(factors) if f.is_Add]
        if len(sums) == 1:  # a number times a sum distributes over it
            factors[sums[0]], scale = sympy.Add(*[scale * t for t in factors[sums[0]].args]), sympy.Integer(1)
        return sympy.Mul(scale, *factors)

    return form.replace(lambda e: e.is_Mul or (e.is_Pow and e.exp.is_Integer and e.exp < 0 and e.base.is_Add), monic)


def _rational_form(form: sympy.Expr, symbols: Sequence[sympy.Symbol]) -> sympy.Expr:
    """``form`` as one fraction ``p / q`` of expanded numerator and denominator (sympy's
    ``cancel``, which treats any other function as a variable), scaled so that ``q``'s leading
    coefficient is 1, as a textbook writes ``V x / (K + x)``; coefficients below 1e-9 of their
    polynomial's largest (a search's round-off) are dropped."""
    try:
        numerator, denominator = sympy.fraction(sympy.cancel(sympy.together(form)))
        if denominator.is_number:
            return form
        gens = sympy.Poly(denominator * numerator).gens
        p, q = sympy.Poly(numerator, *gens), sympy.Poly(denominator, *gens)
    except BasePolynomialError:  # sympy's polynomial code failing on a stand-in must not stop a round
        return form
    lead = q.LC()

    def coefficient(c: sympy.Expr) -> sympy.Expr:
        value = float(c) / float(lead)
        return sympy.Integer(1) if value == 1.0 else sympy.Float(value)

    def cleaned(poly: sympy.Poly) -> sympy.Expr:
        largest = max(abs(float(c)) for c in poly.coeffs())
        return sum((coefficient(c) * sympy.Mul(*[g ** k for g, k in zip(gens, m)])
                    for m, c in poly.terms() if abs(float(c)) > 1e-9 * largest), sympy.Integer(0))

    return cleaned(p) / cleaned(q)


def _real_symbols(n: int) -> Tuple[sympy.Symbol, ...]:
    # The model's inputs are real, which lets sympy write |a|^2 as a^2 rather than re(a)^2 + im(a)^2.
    return sympy.symbols(f"x0:{n}", real=True)


def terms(expr: Expression) -> List[Expression]:
    """The terms of ``expr``'s top-level sum in sympy's canonical form (``[expr]`` if it is no sum).

    Raises:
        ExpressionError: when a term has no node form.
    """
    symbols = _real_symbols(expr.n_inputs)
    form = to_sympy(expr, symbols)
    return [from_sympy(t, symbols) for t in form.args] if isinstance(form, sympy.Add) else [expr]


def total(parts: Sequence[Expression], n_inputs: int) -> Expression:
    """The sum of ``parts`` (0 when there is none), in sympy's canonical form."""
    symbols = _real_symbols(n_inputs)
    return from_sympy(sympy.Add(*[to_sympy(p, symbols) for p in parts]), symbols)


def size(expr: Expression) -> int:
    """Nodes of the expression as sympy writes it (what ``equations()`` shows)."""
    return sum(1 for _ in sympy.preorder_traversal(to_sympy(expr, _real_symbols(expr.n_inputs))))


