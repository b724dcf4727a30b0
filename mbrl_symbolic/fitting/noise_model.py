"""Noise models: each output's predictive variance, fitted on the residuals of its mean (the law and
any learned residual) on rows the member did not train on (its out-of-bag rows).

A noise model is an expression for the log-variance: a constant (homoscedastic), or a searched
function of the inputs (heteroscedastic, bounded to the range of its values on its rows), fitted to
``log(r^2)`` of the residuals ``r`` plus ``-E[log chi^2_1]``, which makes it an estimate of
``log sigma^2(x)``. ``auto`` keeps the heteroscedastic one only where it predicts held-out
residuals better (lower Gaussian negative log-likelihood on the other half of the rows).
"""
import math
from typing import Callable, Tuple

import numpy as np

from mbrl_symbolic.expression import Expression
from mbrl_symbolic.settings import NoiseModel

NOISE_MODELS = tuple(model.value for model in NoiseModel)
# -E[log X] for X ~ chi^2 with 1 degree of freedom: -(digamma(1/2) + log 2).
LOG_CHI2_BIAS = 1.2703628454614782

Search = Callable[[np.ndarray, np.ndarray, Tuple[np.ndarray, np.ndarray]], Expression]
Values = Callable[[Expression, np.ndarray], np.ndarray]


def gaussian_nll(residuals: np.ndarray, logvar: np.ndarray) -> float:
    """Mean negative log-likelihood of ``residuals`` under N(0, exp(logvar)) (elementwise)."""
    return float(np.mean(0.5 * (math.log(2 * math.pi) + logvar + residuals**2 / np.exp(logvar))))


def within_range(logvar: Expression, x: np.ndarray, values: Values) -> Expression:
    """``logvar`` bounded to the range of its values on the rows ``x`` (N, D) it was fitted on:
    ``fmax(fmin(logvar, high), low)``.

    A searched log-variance is a law of the residuals inside the data; beyond them it is a guess
    (a square or an exponential of an input grows without bound), and PETS would sample rewards and
    states from that guess. As MBRL-lib's Gaussian MLP bounds its log-variance by a learned
    minimum and maximum, the noise here stays within what the rows showed; the noise beyond the data
    is what the data showed. A constant law, or one with no finite value on
    ``x``, is returned as it is.
    """
    fitted = values(logvar, x)
    fitted = fitted[np.isfinite(fitted)]
    if not fitted.size or not any(node[0] == "var" for node in logvar.nodes):
        return logvar
    nodes = (("fmax",), ("fmin",), *logvar.nodes, ("const", float(fitted.max())), ("const", float(fitted.min())))
    return Expression(nodes, logvar.n_inputs)


def fit_noise(kind: str, x: np.ndarray, residuals: np.ndarray, search: Search, values: Values,
              floor: float) -> Expression:
    """The log-variance expression of residuals ``residuals`` (N,) at inputs ``x`` (N, D).

    Args:
        kind: ``constant``, ``heteroscedastic`` or ``auto`` (see the module docstring).
        search: fits an expression to ``(x, z)`` with held-out rows (the mean's own search).
        values: evaluates an expression on rows.
        floor: the smallest variance (e.g. the target's round-off), so that an exact law's zero
            residuals give a finite log-variance.
    """
    if kind not in NOISE_MODELS:
        raise ValueError(f"unknown noise model {kind!r}; use one of {', '.join(NOISE_MODELS)}")
    n_inputs = x.shape[1]
    squared = np.minimum(residuals**2, 1e300) + floor
    constant = Expression.constant(math.log(float(np.mean(squared))), n_inputs)
    if kind == "constant" or len(residuals) < 8:
        return constant
    a, b = np.arange(0, len(residuals), 2), np.arange(1, len(residuals), 2)
    z = np.log(squared) + LOG_CHI2_BIAS
    varying = within_range(search(x[a], z[a], (x[b], z[b])), x, values)
    if kind == "heteroscedastic":
        return varying
    half = math.log(float(np.mean(squared[a])))
    predicted = values(varying, x[b])
    # A non-finite log-variance counts as the floor: a heavy penalty, so such a model loses.
    predicted = np.clip(np.where(np.isfinite(predicted), predicted, math.log(floor)), math.log(floor), 700.0)
    varying_nll = gaussian_nll(residuals[b], predicted)
    return varying if varying_nll < gaussian_nll(residuals[b], np.full(len(b), half)) else constant
