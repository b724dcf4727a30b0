"""How a round fits its outputs: the user's groups of :mod:`mbrl_symbolic.settings` themselves (each
knob defined once, there), what the model knows about its data, and the fit's own choices."""
import logging
from dataclasses import dataclass, field, replace
from typing import List, Optional, Tuple

import omegaconf

from mbrl_symbolic import settings as schema
from mbrl_symbolic.checks import ConfigError, check_number
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.regressors import check_regressor, symbol_list
from mbrl_symbolic.variables import Variables, target_expressions

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class FitSettings:
    """How each output of a round is fitted. A direct caller that gives the regressor alone gets
    the shipped model's algorithm: the groups default to the schema's defaults.

    Attributes:
        regressor: the regressor's Hydra node (see :mod:`mbrl_symbolic.regressors`).
        budget, selection, reuse, noise: the user's groups (:mod:`mbrl_symbolic.settings`).
        threads: each search's threads where the regressor node leaves ``n_threads`` null.
        observations: how many leading inputs are the raw observation (the shell is measured on
            them, and a learned reward is searched over the next observation); None: the inputs
            are processed features, the shell is measured on all of them.
        delta: per observation output, whether it is a change of the observation.
        learned_reward: whether the last output is the reward.
        known: per output, an expression the user gave (used instead of a search), or None.
        refit_known: whether a known expression's constants are refitted on each member's rows.
        seeds: per output, expressions the user suggests, which join the search's candidates.
        pool: each member chooses among every member's candidates (:mod:`.pooling`).
        refit_candidates: every candidate's constants are refitted on its search's rows before
            the choice, and constants it cannot tell from zero removed.
        shell_fraction: the fraction of the distinct rows that form the held-out shell.
        reward_over_next_state: a learned reward is searched over the next observation as well
            as the inputs, and each member's dynamics laws are put in for it (where
            ``observations`` says the raw observation leads the inputs).
    """

    regressor: omegaconf.DictConfig
    budget: schema.BudgetConfig = field(default_factory=schema.BudgetConfig)
    selection: schema.SelectionConfig = field(default_factory=schema.SelectionConfig)
    reuse: schema.ReuseConfig = field(default_factory=schema.ReuseConfig)
    noise: schema.NoiseConfig = field(default_factory=schema.NoiseConfig)
    threads: int = field(default_factory=schema.cpu_count)
    observations: Optional[int] = None
    delta: Tuple[bool, ...] = ()
    learned_reward: bool = False
    known: Tuple[Optional[Expression], ...] = ()
    refit_known: bool = False
    seeds: Tuple[Tuple[Expression, ...], ...] = ()
    pool: bool = True
    refit_candidates: bool = True
    shell_fraction: float = 0.2
    reward_over_next_state: bool = True

    def __post_init__(self):
        if isinstance(self.regressor, dict):  # a plain mapping, as a direct caller may give
            object.__setattr__(self, "regressor", omegaconf.OmegaConf.create(self.regressor))
        check_number("shell_fraction", self.shell_fraction, low=0, high=1, strict=True, strict_high=True)
        check_number("threads", self.threads, low=1, integer=True)

    @property
    def rule(self) -> str:
        return schema.SelectionRule(self.selection.rule).value

    @property
    def shell(self) -> bool:
        return schema.Holdout(self.selection.holdout) == schema.Holdout.shell

    @property
    def reward_over_next(self) -> bool:
        """Whether the last output, a learned reward, is searched over the next observation."""
        return self.reward_over_next_state and self.learned_reward and self.observations is not None

    @property
    def noise_model(self) -> Optional[str]:
        return None if self.noise.model is None else schema.NoiseModel(self.noise.model).value

    def reward_over(self, reward: int, n_inputs: int) -> "FitSettings":
        """These settings with the user's equations of output ``reward`` (over the inputs) read
        over ``n_inputs`` columns: the inputs and the next observation."""
        def wider(e: Optional[Expression]) -> Optional[Expression]:
            return None if e is None else Expression(e.nodes, n_inputs)

        return replace(self, known=tuple(wider(e) if i == reward else e for i, e in enumerate(self.known)),
                       seeds=tuple(tuple(map(wider, s)) if i == reward else s for i, s in enumerate(self.seeds)))

    def operator_sets(self) -> Tuple[Optional[str], ...]:
        """The ``allowed_symbols`` the searches of an output take in turn: the regressor's own
        (None), then with ``selection.alternative_symbols`` added; empty where there is nothing to
        alternate."""
        extra = symbol_list(self.selection.alternative_symbols)
        if not extra or "allowed_symbols" not in self.regressor:
            return ()
        base = symbol_list(self.regressor.allowed_symbols)
        added = [s for s in extra if s not in base]
        return (None, ",".join(base + added)) if added else ()

    def shared_searches(self, members: int, outputs: int) -> Optional[int]:
        """The searches per output that ``budget.max_searches`` gives a round of ``members`` x
        ``outputs`` fits, or None where the members search their own rows (the cap does not bind,
        or the shell is not held out); at least one per operator set."""
        cap = self.budget.max_searches
        if cap is None or members * outputs <= cap or not self.shell:
            return None
        return max(1, cap // outputs, len(self.operator_sets()))

    def noise_regressor(self) -> omegaconf.DictConfig:
        """The regressor of noise models: log squared residuals never fit well, so a poor fit must
        not extend the search (``retry_factor`` 1) and the budget is capped at 5e4 evaluations."""
        cfg = self.regressor.copy()
        if "retry_factor" in cfg:
            cfg.retry_factor = 1
        if "max_evaluations" in cfg:
            cfg.max_evaluations = min(int(cfg.max_evaluations), 50_000)
        return cfg


def model_fit_settings(regressor: omegaconf.DictConfig, groups: schema.Groups, variables: Variables,
                       in_size: int) -> FitSettings:
    """The :class:`FitSettings` of a model with these groups and variables; raises
    :class:`~mbrl_symbolic.checks.ConfigError` naming a key that cannot work."""
    known: List[List[Expression]] = target_expressions(
        "priors.known_equations", {k: [v] for k, v in (groups.priors.known_equations or {}).items()}, variables,
        in_size)
    seeds = target_expressions("priors.seed_equations", groups.priors.seed_equations or {}, variables, in_size)
    observed = variables.inputs[:len(variables.observations)] == variables.observations
    settings = FitSettings(
        regressor, groups.budget, groups.selection, groups.reuse, groups.noise,
        threads=groups.backend.threads_per_fit(), observations=len(variables.observations) if observed else None,
        delta=tuple(variables.delta), learned_reward=variables.learned_rewards,
        known=tuple(k[0] if k else None for k in known), refit_known=groups.priors.known_mode == schema.KnownMode.refit,
        seeds=tuple(map(tuple, seeds)))
    sets = settings.operator_sets()
    if sets:
        try:
            check_regressor({**regressor, "allowed_symbols": sets[-1]})
        except ConfigError as e:
            raise ConfigError(f"dynamics_model.selection.alternative_symbols={groups.selection.alternative_symbols}: "
                              f"{str(e).split(': ', 1)[-1]}") from None
    elif symbol_list(groups.selection.alternative_symbols) and "allowed_symbols" not in regressor:
        log.warning("dynamics_model.selection.alternative_symbols=%s is not applied: %s has no allowed_symbols; "
                    "set selection.alternative_symbols=null to silence this", groups.selection.alternative_symbols,
                    regressor._target_)
    return settings
