"""Symbolic regressors: the protocol (:mod:`.base`) and one adapter per library."""
from .base import SELECTION_RULES, FrontEntry, Regressor, RegressorCfg, build, check_regressor, fitted_expression, select_from_front
from .operon import OperonRegressor
from .sindy import SINDyRegressor

__all__ = ["SELECTION_RULES", "FrontEntry", "OperonRegressor", "Regressor", "RegressorCfg", "SINDyRegressor", "build", "check_regressor",
           "fitted_expression", "select_from_front"]
