"""mbrl-symbolic: symbolic-regression world models for MBRL-lib.

Importing the package checks that the supported MBRL-lib stack is installed, registers the
``mbrl_symbolic/Toy1D-v0`` gymnasium environment, and exposes :class:`SymbolicEnsemble`, which
``dynamics_model=symbolic`` selects in MBRL-lib's Hydra configs.
"""
from ._compat import IncompatibleStackError, check_stack

check_stack()

from .envs import TOY_1D_ID, Toy1DEnv  # noqa: E402
from .models import Expression, ModelFileError, SymbolicEnsemble  # noqa: E402

__version__ = "0.1.0"
__all__ = [
    "Expression",
    "IncompatibleStackError",
    "ModelFileError",
    "SymbolicEnsemble",
    "TOY_1D_ID",
    "Toy1DEnv",
]
