"""The symbolic model's fitting settings from its constructor's arguments, each checked."""
import math
from typing import List, Mapping, Optional, Sequence

import omegaconf

from mbrl_symbolic.checks import ConfigError, check_choice, check_int
from mbrl_symbolic.equations import Variables, target_expressions
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.fitting import FitSettings
from mbrl_symbolic.fitting.noise import NOISE_MODELS
from mbrl_symbolic.regressors import SELECTION_RULES


def fit_settings(regressor: omegaconf.DictConfig, variables: Variables, in_size: int, *, model_selection: str,
                 pole_margin: Optional[float], search_rows: Optional[int], reuse_tolerance: Optional[float],
                 known_equations: Optional[Mapping[str, str]], known_equations_mode: str,
                 seed_equations: Optional[Mapping[str, Sequence[str]]], multistep_horizon: int,
                 multistep_iterations: int, noise_model: Optional[str]) -> FitSettings:
    """The :class:`~mbrl_symbolic.fitting.FitSettings` of a :class:`SymbolicEnsemble` (see its
    arguments); raises :class:`~mbrl_symbolic.checks.ConfigError` naming a key that cannot work."""
    check_choice("dynamics_model.model_selection", model_selection, SELECTION_RULES)
    check_choice("dynamics_model.known_equations_mode", known_equations_mode, ("fixed", "refit"))
    if noise_model is not None:
        check_choice("dynamics_model.noise_model", noise_model, NOISE_MODELS)
    for key, value in (("pole_margin", pole_margin), ("reuse_tolerance", reuse_tolerance)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                  or not 0 <= value < math.inf):
            raise ConfigError(f"dynamics_model.{key} must be a number >= 0 or null, got {value!r}.")
    if search_rows is not None:
        check_int("dynamics_model.search_rows", search_rows, 2)
    if check_int("dynamics_model.multistep_horizon", multistep_horizon, 1) > 1 and variables.inputs[:len(
            variables.observations)] != variables.observations:
        raise ConfigError("dynamics_model.multistep_horizon > 1 rolls the observation forward, but with an "
                          "obs_process_fn the model's inputs are processed features: use multistep_horizon=1.")
    known: List[List[Expression]] = target_expressions(
        "known_equations", {k: [v] for k, v in (known_equations or {}).items()}, variables, in_size)
    seeds = target_expressions("seed_equations", seed_equations or {}, variables, in_size)
    return FitSettings(
        regressor, model_selection, None if pole_margin is None else float(pole_margin), search_rows,
        None if reuse_tolerance is None else float(reuse_tolerance), known=tuple(k[0] if k else None for k in known),
        refit_known=known_equations_mode == "refit", seeds=tuple(map(tuple, seeds)),
        multistep_horizon=check_int("dynamics_model.multistep_horizon", multistep_horizon, 1),
        multistep_iterations=check_int("dynamics_model.multistep_iterations", multistep_iterations, 1),
        delta=tuple(variables.delta), noise_model=noise_model, noise_regressor=_smaller(regressor))


def _smaller(regressor: omegaconf.DictConfig) -> omegaconf.DictConfig:
    """The regressor for noise models: log squared residuals never fit well, so a poor fit must not
    extend the search (``retry_factor`` 1) and the budget is capped at 5e4 evaluations."""
    cfg = regressor.copy()
    if "retry_factor" in cfg:
        cfg.retry_factor = 1
    if "max_evaluations" in cfg:
        cfg.max_evaluations = min(int(cfg.max_evaluations), 50_000)
    return cfg
