"""The regressor protocol: how a symbolic-regression library plugs into :class:`SymbolicEnsemble`.

A regressor is a scikit-learn style estimator, configured in its constructor (so a Hydra node with
a ``_target_`` builds it), with ``fit(X, y, eval_set=None)`` on ``X`` of shape (N, D) and ``y`` of
shape (N,), and ``predict(X)``. ``eval_set``, when given, holds held-out ``(X, y)`` rows (a
member's out-of-bag rows) that the regressor may use to stop its search and to choose among its
candidates. After ``fit`` it exposes ``expression_``, the learned
:class:`~mbrl_symbolic.expression.Expression` over the D columns of ``X``, and may expose
``front_``, the candidates it chose from (:class:`~mbrl_symbolic.front.FrontEntry`, smallest
first). It may define ``check_params()``, which raises :class:`~mbrl_symbolic.checks.ConfigError`
for settings that cannot work, so that a bad configuration fails before any data is collected. A
``random_state`` parameter, when present, is set per fit; a ``max_time`` parameter (whole seconds)
lets ``dynamics_model.budget.fit_time_limit`` bound a training round.

Adapters for libraries without ``expression_`` live next to this file, one per library.
"""
from typing import Any, Dict, List, Optional, Protocol, Tuple, Union

import logging

import hydra
import numpy as np
import omegaconf

from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.expression import Expression

log = logging.getLogger(__name__)

RegressorCfg = Union[Dict[str, Any], omegaconf.DictConfig]


class Regressor(Protocol):
    expression_: Expression

    def fit(self, X: np.ndarray, y: np.ndarray, eval_set: Optional[Tuple[np.ndarray, np.ndarray]] = None
            ) -> "Regressor": ...

    def predict(self, X: np.ndarray) -> np.ndarray: ...


def symbol_list(symbols: Any) -> List[str]:
    """The operator symbols of a comma-separated ``allowed_symbols`` string (None: none), in order."""
    return [s.strip() for s in str(symbols or "").split(",") if s.strip()]


def as_config(cfg: RegressorCfg) -> omegaconf.DictConfig:
    """A plain, resolved copy of a regressor node (nested Hydra nodes arrive as DictConfig)."""
    container = cfg if isinstance(cfg, dict) else omegaconf.OmegaConf.to_container(cfg, resolve=True)
    return omegaconf.OmegaConf.create(container)


def build(cfg: omegaconf.DictConfig, **overrides: Any) -> Regressor:
    return hydra.utils.instantiate(cfg, **overrides)


def check_regressor(cfg: RegressorCfg) -> Tuple[omegaconf.DictConfig, bool]:
    """Builds the regressor once to fail early on a node that cannot work. Returns the node and
    whether the regressor takes a ``max_time`` budget (seconds)."""
    cfg = as_config(cfg)
    target = cfg.get("_target_")
    if not target:
        raise ConfigError("dynamics_model.regressor needs a _target_, e.g. mbrl_symbolic.regressors.OperonRegressor.")
    try:
        estimator = build(cfg)
    except hydra.errors.InstantiationException as e:
        cause = e.__cause__
        if isinstance(cause, ConfigError):
            raise cause
        if cause is None or isinstance(cause, (ImportError, AttributeError, TypeError, ValueError)):
            # Hydra's wording already names the target and what is wrong with the call.
            raise ConfigError(f"dynamics_model.regressor: cannot build {target}: {e}") from e
        raise
    for method in ("fit", "predict"):
        if not callable(getattr(estimator, method, None)):
            raise ConfigError(f"dynamics_model.regressor: {target} has no {method}() method.")
    check = getattr(estimator, "check_params", None)
    if callable(check):
        check()
    return cfg, hasattr(estimator, "max_time")


def checked_regressor(regressor: RegressorCfg, time_limit: Optional[float]) -> Tuple[omegaconf.DictConfig, Optional[float]]:
    """The regressor node, checked by building it once, and the round time limit that applies to
    it (None for a regressor without a ``max_time`` parameter, which its own iteration limits bound)."""
    cfg, time_boundable = check_regressor(regressor)
    if time_limit is not None and not time_boundable:
        log.warning("dynamics_model.budget.fit_time_limit=%g is not applied: %s has no max_time parameter",
                 time_limit, cfg._target_)
        time_limit = None
    return cfg, time_limit


def fitted_expression(estimator: Regressor) -> Expression:
    """The expression a fitted regressor learned."""
    expression = getattr(estimator, "expression_", None)
    if not isinstance(expression, Expression):
        raise TypeError(
            f"{type(estimator).__name__} exposes no `expression_` after fit; wrap it in an adapter "
            "(see mbrl_symbolic.regressors.operon and .sindy).")
    return expression
