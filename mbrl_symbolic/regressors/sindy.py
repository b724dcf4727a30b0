"""A pysindy backend: sparse regression over a polynomial + trigonometric feature library."""
from typing import List, Optional

import numpy as np
import pysindy

from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.expression import Expression, Node


class SINDyRegressor:
    """Sparse linear combination of polynomial and Fourier features, fitted by pysindy's STLSQ.

    Features of ``X`` (N, D): all monomials up to ``degree`` (pysindy ``PolynomialLibrary``) and
    ``sin(k x_j)``, ``cos(k x_j)`` for ``k = 1..n_frequencies`` (``FourierLibrary``). After
    :meth:`fit`, ``expression_`` is the learned sum as an :class:`Expression`.

    Args:
        degree (int): highest polynomial degree. Defaults to 2.
        n_frequencies (int): number of Fourier frequencies; 0 turns them off. Defaults to 1.
        threshold (float): STLSQ's sparsity threshold on coefficient magnitude. Defaults to 0.02.
        alpha (float): STLSQ's ridge penalty. Defaults to 0.05.
        max_iter (int): STLSQ iterations. Defaults to 20.
        random_state: accepted for interface parity with stochastic regressors; STLSQ is
            deterministic.
    """

    def __init__(
        self,
        degree: int = 2,
        n_frequencies: int = 1,
        threshold: float = 0.02,
        alpha: float = 0.05,
        max_iter: int = 20,
        random_state: Optional[int] = None,
    ):
        self.degree = degree
        self.n_frequencies = n_frequencies
        self.threshold = threshold
        self.alpha = alpha
        self.max_iter = max_iter
        self.random_state = random_state

    def check_params(self) -> None:
        """Raises :class:`ConfigError` for settings STLSQ cannot use."""
        if self.degree < 1 or self.n_frequencies < 0 or self.threshold < 0 or self.alpha < 0 or self.max_iter < 1:
            raise ConfigError(
                "SINDyRegressor needs degree >= 1, n_frequencies >= 0, threshold >= 0, alpha >= 0 and "
                f"max_iter >= 1; got degree={self.degree}, n_frequencies={self.n_frequencies}, "
                f"threshold={self.threshold}, alpha={self.alpha}, max_iter={self.max_iter}.")

    def _features(self, X: np.ndarray) -> np.ndarray:
        blocks = [self.poly_.transform(X)]
        if self.n_frequencies:
            blocks.append(self.fourier_.transform(X))
        return np.asarray(np.hstack(blocks))  # plain ndarray, not pysindy's AxesArray

    def fit(self, X: np.ndarray, y: np.ndarray, eval_set=None) -> "SINDyRegressor":
        """Fits on all of ``X``, ``y``; STLSQ has no use for held-out rows (``eval_set``)."""
        self.check_params()
        X = np.asarray(X, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64).reshape(-1)
        n_inputs = X.shape[1]
        self.poly_ = pysindy.PolynomialLibrary(degree=self.degree).fit(X)
        terms = [_monomial(powers) for powers in self.poly_.powers_]
        if self.n_frequencies:
            self.fourier_ = pysindy.FourierLibrary(n_frequencies=self.n_frequencies).fit(X)
            for k in range(1, self.n_frequencies + 1):  # pysindy's column order
                for j in range(n_inputs):
                    arg: List[Node] = [("mul",), ("const", float(k)), ("var", j)]
                    terms += [[("sin",)] + arg, [("cos",)] + arg]
        features = self._features(X)
        optimizer = pysindy.STLSQ(threshold=self.threshold, alpha=self.alpha, max_iter=self.max_iter)
        optimizer.fit(features, y[:, None])
        self.coef_ = np.asarray(optimizer.coef_, dtype=np.float64).reshape(-1)

        nodes: List[Node] = []
        active = [(c, t) for c, t in zip(self.coef_, terms) if c != 0.0]
        for i, (coef, term) in enumerate(active):
            if i < len(active) - 1:
                nodes.append(("add",))
            nodes += [("mul",), ("const", float(coef))] + term
        self.expression_ = Expression(tuple(nodes) or (("const", 0.0),), n_inputs)
        return self

    def predict(self, X: np.ndarray) -> np.ndarray:
        return self._features(np.asarray(X, dtype=np.float64)) @ self.coef_


def _monomial(powers: np.ndarray) -> List[Node]:
    factors = [("var", int(j)) for j, p in enumerate(powers) for _ in range(int(p))]
    if not factors:
        return [("const", 1.0)]
    return [("mul",)] * (len(factors) - 1) + factors
