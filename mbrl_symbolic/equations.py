"""Expressions as equations a researcher reads: sympy (both ways), LaTeX and Markdown."""
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import sympy
from sympy.codegen.cfunctions import log1p

from mbrl_symbolic.checks import ConfigError, check_names
from mbrl_symbolic.expression import ARITY, BINARY, UNARY, Expression, ExpressionError, Node
from mbrl_symbolic.parsing import ParseError, parse
from mbrl_symbolic.variable_names import known_names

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
    stack: List[sympy.Expr] = []
    for node in reversed(expr.nodes):
        op = node[0]
        if op == "var":
            stack.append(symbols[int(node[1])])
        elif op == "const":
            stack.append(sympy.Float(float(node[1])))
        elif ARITY[op] == 1:
            stack.append(SYMPY_UNARY[op](stack.pop()))
        else:
            left = stack.pop()
            stack.append(SYMPY_BINARY[op](left, stack.pop()))
        if real and stack[-1].is_number:
            value = stack[-1]
            if not (value.is_extended_real and value.is_finite) or not math.isfinite(float(value)):
                raise ExpressionError(f"{value} is not a finite real double")
            stack[-1] = sympy.Float(float(value))
    return stack[0]


_FROM_SYMPY_UNARY = {sympy.sin: "sin", sympy.cos: "cos", sympy.tan: "tan", sympy.asin: "asin", sympy.acos: "acos",
                     sympy.atan: "atan", sympy.sinh: "sinh", sympy.cosh: "cosh", sympy.tanh: "tanh",
                     sympy.exp: "exp", sympy.log: "log", sympy.Abs: "abs", sympy.ceiling: "ceil",
                     sympy.floor: "floor", log1p: "log1p"}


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
            try:
                value = float(e)
            except TypeError as error:  # e.g. a complex constant
                raise ExpressionError(f"{e} is not a real number") from error
            if not math.isfinite(value):
                raise ExpressionError(f"{e} is not a finite number")
            nodes.append(("const", value))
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
        chain("mul", [lambda f=f: emit(f) for f in factors])

    def emit_power(base: sympy.Expr, exponent: sympy.Expr) -> None:
        # Integer and half-integer powers become operators, so that no exponent is a constant that
        # a later refit could move off an integer (which would make negative bases NaN).
        if exponent == 2:
            nodes.append(("square",))
            emit(base)
        elif exponent == sympy.Rational(1, 2):
            nodes.append(("sqrt",))
            emit(base)
        elif exponent in (3, 4):
            nodes.extend([("mul",)] if exponent == 3 else [("square",)])
            emit(base) if exponent == 3 else None
            nodes.append(("square",))
            emit(base)
        elif exponent.is_number and exponent < 0 and (-exponent in (1, 2, 3, 4) or -exponent == sympy.Rational(1, 2)):
            b = _aq_argument(sympy.Pow(base, exponent))
            if b is not None:
                nodes.extend([("aq",), ("const", 1.0)])
                return emit(b)
            nodes.extend([("div",), ("const", 1.0)])
            emit(base) if exponent == -1 else emit_power(base, -exponent)
        else:
            nodes.append(("pow",))
            emit(base)
            emit(exponent)

    emit(expr)
    return Expression(tuple(nodes), len(symbols))


def _aq_argument(factor: sympy.Expr):
    """``b`` when ``factor`` is ``(1 + b^2)^(-1/2)``, else None."""
    if not (isinstance(factor, sympy.Pow) and factor.exp == sympy.Rational(-1, 2) and isinstance(factor.base, sympy.Add)):
        return None
    one, square = sorted(factor.base.args, key=lambda t: not t.is_number) if len(factor.base.args) == 2 else (0, 0)
    if not (one.is_number and float(one) == 1.0):
        return None
    scale, rest = square.as_coeff_Mul()  # c * b^2 with c > 0 is (sqrt(c) b)^2
    if isinstance(rest, sympy.Pow) and rest.exp == 2 and scale.is_number and scale > 0:
        return sympy.sqrt(scale) * rest.base
    return None


def simplified(expr: Expression) -> Expression:
    """``expr`` through sympy's canonical form: constant sub-trees folded, sums and products
    flattened, numbers distributed over sums (e.g. a standardised input ``w * (x - m) / s``
    becomes ``c * x + d``), so that the node count is the one a reader sees. Returns ``expr``
    itself when that form has no node form or is not smaller."""
    symbols = _real_symbols(expr.n_inputs)
    try:
        out = from_sympy(to_sympy(expr, symbols, real=True), symbols)
    except (ExpressionError, RecursionError, ArithmeticError, TypeError, ValueError):  # the last three: sympy's
        return expr
    return out if len(out.nodes) <= len(expr.nodes) else expr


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


@dataclass(frozen=True)
class Variables:
    """What a model's inputs and outputs mean, for writing its expressions as equations.

    Args:
        inputs (list of str): one name per model input column.
        observations (list of str): one name per observation output (the next state's names get
            a prime).
        actions (list of str): the action names among the inputs (none when the inputs are a
            processed observation).
        target_is_delta (bool): whether observation outputs are changes of the observation.
        no_delta_list (list of int): observation outputs that are next values, not changes.
        learned_rewards (bool): whether the last output is the reward.
    """

    inputs: List[str]
    observations: List[str]
    actions: List[str]
    target_is_delta: bool = True
    no_delta_list: List[int] = field(default_factory=list)
    learned_rewards: bool = False

    @property
    def delta(self) -> List[bool]:
        """Per observation output, whether it is a change of the observation."""
        return [self.target_is_delta and o not in self.no_delta_list for o in range(len(self.observations))]

    @property
    def outputs(self) -> List[str]:
        """The outputs' names as equations write them without the prime (``reward`` last, if learned)."""
        return [*self.observations, *(["reward"] if self.learned_rewards else [])]

    def equations(self, outputs: Sequence[Expression], digits: int = 0) -> List[sympy.Eq]:
        """Per output, ``name' = ...`` (or ``reward = ...``), constants rounded to ``digits``
        significant digits when ``digits`` > 0."""
        return [self.equation(o, expr, digits) for o, expr in enumerate(outputs)]

    def equation(self, output: int, expr: Expression, digits: int = 0) -> sympy.Eq:
        """Output ``output``'s equation with ``expr`` as its model."""
        symbols = {name: sympy.Symbol(name, real=True) for name in [*self.inputs, *self.observations]}
        rhs = to_sympy(expr, [symbols[name] for name in self.inputs])
        if output < len(self.observations):
            name = self.observations[output]
            if self.target_is_delta and output not in self.no_delta_list:
                rhs = symbols[name] + rhs
            lhs = sympy.Symbol(name + "'")
        else:
            lhs = sympy.Symbol("reward")
        if digits:
            rhs = rhs.xreplace({f: sympy.Float(f, digits) for f in rhs.atoms(sympy.Float)})
        return sympy.Eq(lhs, rhs, evaluate=False)


def target_expressions(key: str, given: Mapping[str, Sequence[str]], variables: Variables, in_size: int
                       ) -> List[List[Expression]]:
    """Per output, the expressions of ``given`` (output name -> next-value equations over the
    input names, read by :func:`mbrl_symbolic.parsing.parse`) in the model's target form: the
    change of the observation for delta outputs. ``key`` names the setting in errors."""
    unknown = sorted(set(given) - set(variables.outputs))
    if unknown:
        raise ConfigError(f"dynamics_model.{key}: unknown output(s) {', '.join(unknown)}; the outputs are "
                          f"{', '.join(variables.outputs)}.")
    parsed: List[List[Expression]] = [[] for _ in variables.outputs]
    for name, texts in given.items():
        o = variables.outputs.index(name)
        for text in ([texts] if isinstance(texts, str) else texts):
            try:
                expr = parse(str(text), variables.inputs)
            except ParseError as e:
                raise ConfigError(f"dynamics_model.{key}.{name}: {e}") from None
            if o < len(variables.observations) and variables.delta[o]:
                if name not in variables.inputs:
                    raise ConfigError(f"dynamics_model.{key}.{name}: the model predicts the change of {name}, which "
                                      f"is not among its inputs ({', '.join(variables.inputs)}).")
                expr = Expression((("sub",), *expr.nodes, ("var", variables.inputs.index(name))), in_size)
            parsed[o].append(expr)
    return parsed


def model_variables(in_size: int, obs_size: int, obs_names: Optional[Sequence[str]],
                    act_names: Optional[Sequence[str]], obs_process_fn: Optional[str], target_is_delta: bool,
                    no_delta_list: Optional[Sequence[int]], learned_rewards: bool, env: Optional[str] = None
                    ) -> Variables:
    """The :class:`Variables` of a model with MBRL-lib's ``[obs, act] -> [obs, reward?]`` layout.

    Names not given come from ``env``'s documented variables
    (:data:`mbrl_symbolic.variable_names.KNOWN`) when their number fits, else ``obs_i`` and
    ``act_i``. With an ``obs_process_fn`` the inputs are not the raw observation: they are named
    ``u_0 ... u_{in_size-1}`` and ``act_names`` is not used.
    """
    known_obs, known_act = known_names(env)
    if obs_names is None and known_obs is not None and len(known_obs) == obs_size:
        obs_names = known_obs
    if act_names is None and known_act is not None and len(known_act) == in_size - obs_size:
        act_names = known_act
    observations = check_names("obs_names", obs_names, obs_size, "obs")
    if obs_process_fn is None:
        actions = check_names("act_names", act_names, in_size - obs_size, "act")
        inputs = observations + actions
        if len(set(inputs)) != len(inputs):
            raise ConfigError(f"obs_names and act_names must not share a name, got {inputs}.")
    else:
        actions, inputs = [], [f"u_{j}" for j in range(in_size)]
    return Variables(inputs, observations, actions, bool(target_is_delta), [int(i) for i in no_delta_list or []],
                     bool(learned_rewards))


def noise_term(logvar: Expression, variables: Variables, digits: int = 4) -> str:
    """A noise model as the reader writes it: ``N(0, 0.01^2)`` for a constant log-variance,
    ``N(0, exp(...))`` for one that depends on the inputs."""
    if len(logvar.nodes) == 1 and logvar.nodes[0][0] == "const":
        return f"N(0, {math.exp(0.5 * float(logvar.nodes[0][1])):.{digits}g}^2)"
    symbols = [sympy.Symbol(name, real=True) for name in variables.inputs]
    form = to_sympy(logvar, symbols)
    form = form.xreplace({f: sympy.Float(f, digits) for f in form.atoms(sympy.Float)}) if digits else form
    return f"N(0, exp({form}))"


def report(members: Sequence[Sequence[Expression]], elites: Sequence[int], variables: Variables,
           fit_rounds: int, digits: int = 4, fronts: Sequence[Sequence[Sequence[Any]]] = (),
           logvars: Sequence[Sequence[Expression]] = ()) -> Dict[str, Any]:
    """Every member's equations as text and LaTeX, with the elites marked, each output's
    candidates (``fronts[m][o]``: entries with ``size``, ``error``, ``expression``) as size,
    held-out mean squared error and equation, and the noise models of a probabilistic ensemble
    (``equations.json``)."""
    entries = []
    for m, outputs in enumerate(members):
        eqs = variables.equations(outputs, digits)
        entries.append({
            "member": m,
            "elite": m in elites,
            "equations": {str(e.lhs): str(e.rhs) for e in eqs},
            "latex": {sympy.latex(e.lhs): sympy.latex(e.rhs) for e in eqs},
        })
        if logvars:
            entries[-1]["noise"] = {str(eq.lhs): noise_term(lv, variables, digits) for eq, lv in zip(eqs, logvars[m])}
        if fronts:
            entries[-1]["fronts"] = {
                str(eq.lhs): [{"size": c.size, "error": c.error if math.isfinite(c.error) else None,
                               "equation": str(variables.equation(o, c.expression, digits).rhs)} for c in front]
                for o, (eq, front) in enumerate(zip(eqs, fronts[m]))}
    return {"fit_rounds": fit_rounds, "elite_models": list(elites), "inputs": list(variables.inputs),
            "members": entries}


def markdown(report: Dict[str, Any]) -> str:
    """The elites' equations of a :func:`report` as Markdown with LaTeX (``equations.md``)."""
    lines = [f"# Learned equations after fit {report['fit_rounds']}", ""]
    for entry in report["members"]:
        if entry["elite"]:
            lines += [f"## Member {entry['member']} (elite)", ""]
            lines += [f"$$ {lhs} = {rhs} $$" for lhs, rhs in entry["latex"].items()]
            lines += [f"- noise of {lhs}: `{term}`" for lhs, term in entry.get("noise", {}).items()]
            lines.append("")
    return "\n".join(lines)
