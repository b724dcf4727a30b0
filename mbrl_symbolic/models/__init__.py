"""World models inside MBRL-lib: the symbolic ensemble."""
from mbrl_symbolic._compat import allow_mbrl_checkpoints, check_stack

check_stack()  # before mbrl is imported: a broken stack gets one message naming the fix
allow_mbrl_checkpoints()

from .symbolic_ensemble import SymbolicEnsemble  # noqa: E402

__all__ = ["SymbolicEnsemble"]
