"""What a model's inputs and outputs are called, for equations that read ``theta_dot' = ...``
rather than ``obs_3' = ...``: the documented variable names of environments the plugin can build
(:data:`KNOWN`), a model's :class:`Variables`, and equations the user writes in those names read
into the model's target form."""
import re
from dataclasses import dataclass, field
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import sympy

from mbrl_symbolic.algebra import to_sympy
from mbrl_symbolic.checks import ConfigError, check_names
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.parsing import ParseError, parse

# name (as in MBRL-lib's overrides.env, without a gym___ prefix or -vN suffix) -> (obs, act)
KNOWN: Dict[str, Tuple[List[str], List[str]]] = {
    # The plugin's own and MBRL-lib's.
    "toy_1d": (["s"], ["a"]),
    "cartpole_continuous": (["x", "x_dot", "theta", "theta_dot"], ["force"]),
    # gymnasium classic control.
    "CartPole": (["x", "x_dot", "theta", "theta_dot"], ["push"]),
    "MountainCar": (["position", "velocity"], ["push"]),
    "MountainCarContinuous": (["position", "velocity"], ["force"]),
    "Pendulum": (["cos_theta", "sin_theta", "theta_dot"], ["torque"]),
    "Acrobot": (["cos_theta1", "sin_theta1", "cos_theta2", "sin_theta2", "theta1_dot", "theta2_dot"], ["torque"]),
    # gymnasium MuJoCo: slider position, hinge angle, then their velocities.
    "InvertedPendulum": (["x", "theta", "x_dot", "theta_dot"], ["force"]),
}


def known_names(env: Optional[str]) -> Tuple[Optional[List[str]], Optional[List[str]]]:
    """The (observation, action) names of ``env`` (e.g. ``gym___InvertedPendulum-v4``), or
    ``(None, None)`` for an environment without a table entry."""
    if not env:
        return None, None
    base = re.sub(r"-v\d+$", "", str(env).removeprefix("gym___"))
    obs, act = KNOWN.get(base, (None, None))
    return (list(obs), list(act)) if obs is not None else (None, None)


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

    def reward_law(self, expr: Expression, digits: int = 0) -> sympy.Eq:
        """``reward = ...`` for a reward law over the inputs and the next observation (``name'``)."""
        names = [*self.inputs, *(name + "'" for name in self.observations)]
        rhs = to_sympy(expr, [sympy.Symbol(name, real=True) for name in names])
        if digits:
            rhs = rhs.xreplace({f: sympy.Float(f, digits) for f in rhs.atoms(sympy.Float)})
        return sympy.Eq(sympy.Symbol("reward"), rhs, evaluate=False)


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
    (:data:`KNOWN`) when their number fits, else ``obs_i`` and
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
