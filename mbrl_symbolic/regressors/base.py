"""The regressor protocol: how a symbolic-regression library plugs into :class:`SymbolicEnsemble`.

A regressor is a scikit-learn style estimator, configured in its constructor (so a Hydra node with
a ``_target_`` builds it), with ``fit(X, y, eval_set=None)`` on ``X`` of shape (N, D) and ``y`` of
shape (N,), and ``predict(X)``. ``eval_set``, when given, holds held-out ``(X, y)`` rows (a
member's out-of-bag rows) that the regressor may use to stop its search and to choose among its
candidates. After ``fit`` it exposes ``expression_``, the learned
:class:`~mbrl_symbolic.expression.Expression` over the D columns of ``X``, and may expose
``front_``, the candidates it chose from (:class:`FrontEntry`, smallest first). It may define
``check_params()``, which raises :class:`~mbrl_symbolic.checks.ConfigError` for settings that
cannot work, so that a bad configuration fails before any data is collected. A ``random_state``
parameter, when present, is set per fit; a ``max_time`` parameter (whole seconds) lets
``dynamics_model.fit_time_limit`` bound a training round.

Adapters for libraries without ``expression_`` live next to this file, one per library.
"""
import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Protocol, Tuple, Union

import hydra
import numpy as np
import omegaconf

from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.expression import Expression

RegressorCfg = Union[Dict[str, Any], omegaconf.DictConfig]


class Regressor(Protocol):
    expression_: Expression

    def fit(self, X: np.ndarray, y: np.ndarray, eval_set: Optional[Tuple[np.ndarray, np.ndarray]] = None
            ) -> "Regressor": ...

    def predict(self, X: np.ndarray) -> np.ndarray: ...


@dataclass
class FrontEntry:
    """One candidate of a search: its expression, its size in nodes, the mean squared error of
    its predictions on the held-out rows and that mean's standard error (NaN without held-out
    rows; the standard error also with fewer than 3), and information criteria on the training
    rows (e.g. ``{"bic": ..., "mdl": ...}``)."""

    expression: Expression
    size: int
    error: float = math.nan
    se: float = math.nan
    criteria: Dict[str, float] = field(default_factory=dict)

    @staticmethod
    def scored(expression: Expression, size: int, squared_errors: np.ndarray,
               criteria: Optional[Dict[str, float]] = None) -> "FrontEntry":
        """An entry with its held-out error and standard error from per-row squared errors."""
        e = np.where(np.isfinite(squared_errors), squared_errors, np.inf)
        n = len(e)
        se = float(np.std(e, ddof=1) / math.sqrt(n)) if n >= 3 and np.isfinite(e).all() else math.nan
        return FrontEntry(expression, size, float(np.mean(e)) if n else math.nan, se, dict(criteria or {}))


SELECTION_RULES = ("one_se", "best", "bic", "mdl")


def select_from_front(front: List[FrontEntry], rule: str) -> int:
    """The index of the candidate that ``rule`` picks.

    ``one_se`` is the one-standard-error rule of cross-validated model selection: the smallest
    candidate whose held-out error is within one standard error of the lowest held-out error,
    so that a larger expression must predict unseen rows measurably better to be kept (on
    noise-free data that keeps the accurate law, on noisy data it drops terms that only fit the
    noise). ``best`` is the lowest held-out error, ``bic`` / ``mdl`` the lowest criterion. Without
    held-out errors ``one_se`` and ``best`` fall back to ``bic``, and without criteria ``bic`` and
    ``mdl`` fall back to ``best``; with neither, the first (smallest) candidate.
    """
    held_out = not any(math.isnan(e.error) for e in front)
    if rule in ("bic", "mdl") and not all(rule in e.criteria for e in front):
        rule = "best" if held_out else "first"
    if rule in ("one_se", "best") and not held_out:
        rule = "bic" if all("bic" in e.criteria for e in front) else "first"
    if rule == "first" or len(front) == 1:
        return 0
    if rule in ("bic", "mdl"):
        return min(range(len(front)), key=lambda i: front[i].criteria[rule])
    best = min(range(len(front)), key=lambda i: (front[i].error, front[i].size))
    if rule == "best" or not math.isfinite(front[best].se):
        return best
    threshold = front[best].error + front[best].se
    return min((i for i in range(len(front)) if front[i].error <= threshold), key=lambda i: (front[i].size, front[i].error))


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


def fitted_expression(estimator: Regressor) -> Expression:
    """The expression a fitted regressor learned."""
    expression = getattr(estimator, "expression_", None)
    if not isinstance(expression, Expression):
        raise TypeError(
            f"{type(estimator).__name__} exposes no `expression_` after fit; wrap it in an adapter "
            "(see mbrl_symbolic.regressors.operon and .sindy).")
    return expression
