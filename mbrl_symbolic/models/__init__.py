"""World models: symbolic expressions and the ensemble that runs them inside MBRL-lib."""
from .expression import Expression, ExpressionError
from .symbolic_ensemble import ModelFileError, SymbolicEnsemble

__all__ = ["Expression", "ExpressionError", "ModelFileError", "SymbolicEnsemble"]
