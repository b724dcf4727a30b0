"""mbrl-symbolic: symbolic-regression world models for MBRL-lib.

``dynamics_model=symbolic`` selects :class:`SymbolicEnsemble` in MBRL-lib's Hydra configs. The
names below are imported on first use, so that the pure parts (e.g. ``mbrl_symbolic.expression``)
import without mbrl, gymnasium or torch; importing the model checks the MBRL-lib stack first and
raises one :class:`IncompatibleStackError` naming the fix.
"""
import importlib
from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    "SymbolicEnsemble": "mbrl_symbolic.models",
    "Expression": "mbrl_symbolic.expression",
    "ModelFileError": "mbrl_symbolic.persistence",
    "ConfigError": "mbrl_symbolic.checks",
    "IncompatibleStackError": "mbrl_symbolic._compat",
    "Toy1DEnv": "mbrl_symbolic.envs",
    "TOY_1D_ID": "mbrl_symbolic.envs",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'mbrl_symbolic' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)


def __dir__():
    return sorted(list(globals()) + __all__)
