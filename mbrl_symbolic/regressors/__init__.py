"""Symbolic regressors: the protocol (:mod:`.base`) and one adapter per library."""
from .base import Regressor, RegressorCfg, build, check_regressor, checked_regressor, fitted_expression, symbol_list
from .operon import OperonRegressor
from .sindy import SINDyRegressor

__all__ = ["OperonRegressor", "Regressor", "RegressorCfg", "SINDyRegressor", "build", "check_regressor",
           "checked_regressor", "fitted_expression", "symbol_list"]
