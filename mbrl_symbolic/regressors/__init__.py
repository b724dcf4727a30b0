"""The door through which a symbolic-regression library plugs into :class:`SymbolicEnsemble`.

A regressor is any scikit-learn style estimator, configured in its constructor, with
``fit(X, y)`` on ``X`` of shape (N, D) and ``y`` of shape (N,), and ``predict(X)``. After
``fit`` it either exposes ``expression_`` (an :class:`~mbrl_symbolic.models.expression.Expression`
over the D columns) or is a ``pyoperon.sklearn.SymbolicRegressor``, which is read directly.
"""
from mbrl_symbolic.models.expression import Expression

from .operon import expression_from_operon, is_operon
from .sindy import SINDyRegressor


def fitted_expression(estimator, n_inputs: int) -> Expression:
    """Returns the expression a fitted regressor learned, whatever its library."""
    expression = getattr(estimator, "expression_", None)
    if isinstance(expression, Expression):
        return expression
    if is_operon(estimator):
        return expression_from_operon(estimator, n_inputs)
    raise TypeError(
        f"{type(estimator).__name__} exposes no `expression_` after fit and is not a "
        "pyoperon SymbolicRegressor; wrap it in an adapter (see mbrl_symbolic.regressors.sindy)."
    )


__all__ = ["SINDyRegressor", "fitted_expression", "expression_from_operon"]
