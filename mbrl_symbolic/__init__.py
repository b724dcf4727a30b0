"""mbrl-symbolic: symbolic-regression world models for MBRL-lib.

``dynamics_model=symbolic`` selects :class:`SymbolicEnsemble` in MBRL-lib's Hydra configs. The
names below are imported on first use, so that the pure parts (e.g. ``mbrl_symbolic.expression``)
import without mbrl, gymnasium or torch; importing the model checks the MBRL-lib stack first and
raises one :class:`IncompatibleStackError` naming the fix.

Importing any part of the plugin also registers its gymnasium envs (``mbrl_symbolic/Toy1D-v0``,
``mbrl_symbolic/Swimmer-v4``) and adapts MBRL-lib 0.2.0 to gymnasium 1.x, each once gymnasium or
the MBRL-lib module concerned is imported (:mod:`mbrl_symbolic._compat`): importing nothing here.
"""
import importlib
from typing import Any

from mbrl_symbolic import _compat
from mbrl_symbolic.envs import registration as _registration

__version__ = "1.0.0"

_compat.adapt_mbrl()
_registration.register_on_gymnasium_import()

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
