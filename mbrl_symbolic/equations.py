"""Expressions as equations a researcher reads: sympy, LaTeX and Markdown."""
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence

import sympy

from mbrl_symbolic.checks import ConfigError, check_names
from mbrl_symbolic.expression import ARITY, BINARY, UNARY, Expression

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
    "log1p": lambda a: sympy.log(1 + a),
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


def to_sympy(expr: Expression, symbols: Sequence[sympy.Symbol]) -> sympy.Expr:
    """``expr`` with input ``j`` replaced by ``symbols[j]``."""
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
    return stack[0]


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

    def equations(self, outputs: Sequence[Expression], digits: int = 0) -> List[sympy.Eq]:
        """Per output, ``name' = ...`` (or ``reward = ...``), constants rounded to ``digits``
        significant digits when ``digits`` > 0."""
        symbols = {name: sympy.Symbol(name) for name in [*self.inputs, *self.observations]}
        inputs = [symbols[name] for name in self.inputs]
        equations = []
        for o, expr in enumerate(outputs):
            rhs = to_sympy(expr, inputs)
            if o < len(self.observations):
                name = self.observations[o]
                if self.target_is_delta and o not in self.no_delta_list:
                    rhs = symbols[name] + rhs
                lhs = sympy.Symbol(name + "'")
            else:
                lhs = sympy.Symbol("reward")
            if digits:
                rhs = rhs.xreplace({f: sympy.Float(f, digits) for f in rhs.atoms(sympy.Float)})
            equations.append(sympy.Eq(lhs, rhs, evaluate=False))
        return equations


def model_variables(in_size: int, obs_size: int, obs_names: Optional[Sequence[str]],
                    act_names: Optional[Sequence[str]], obs_process_fn: Optional[str], target_is_delta: bool,
                    no_delta_list: Optional[Sequence[int]], learned_rewards: bool) -> Variables:
    """The :class:`Variables` of a model with MBRL-lib's ``[obs, act] -> [obs, reward?]`` layout.

    Names default to ``obs_i`` and ``act_i``. With an ``obs_process_fn`` the inputs are not the raw
    observation: they are named ``u_0 ... u_{in_size-1}`` and ``act_names`` is not used.
    """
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


def report(members: Sequence[Sequence[Expression]], elites: Sequence[int], variables: Variables,
           fit_rounds: int, digits: int = 4) -> Dict[str, Any]:
    """Every member's equations as text and LaTeX, with the elites marked (``equations.json``)."""
    entries = []
    for m, outputs in enumerate(members):
        eqs = variables.equations(outputs, digits)
        entries.append({
            "member": m,
            "elite": m in elites,
            "equations": {str(e.lhs): str(e.rhs) for e in eqs},
            "latex": {sympy.latex(e.lhs): sympy.latex(e.rhs) for e in eqs},
        })
    return {"fit_rounds": fit_rounds, "elite_models": list(elites), "inputs": list(variables.inputs),
            "members": entries}


def markdown(report: Dict[str, Any]) -> str:
    """The elites' equations of a :func:`report` as Markdown with LaTeX (``equations.md``)."""
    lines = [f"# Learned equations after fit {report['fit_rounds']}", ""]
    for entry in report["members"]:
        if entry["elite"]:
            lines += [f"## Member {entry['member']} (elite)", ""]
            lines += [f"$$ {lhs} = {rhs} $$" for lhs, rhs in entry["latex"].items()]
            lines.append("")
    return "\n".join(lines)
