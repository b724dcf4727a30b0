"""Evaluating an ensemble's expressions on tensors: the protocol (:mod:`.base`), the flat constant
vector's layout (:mod:`.constants`), the traced torch path (:mod:`.traced`), the compiled planner
path (:mod:`.compiled`, its C source in :mod:`.c_source`, built and cached by :mod:`.c_build`), the
output guard, the noise models' log-variances and the members' data support."""
from .base import Evaluator
from .compiled import CompiledEvaluator
from .constants import constant_offsets, flat_constants, members_with_constants
from .guard import OutputGuard
from .log_variance import LogVariance
from .support import DataSupport
from .traced import TracedEvaluator, compile_expression

EVALUATORS = {"compiled": CompiledEvaluator, "torch": TracedEvaluator}

__all__ = ["EVALUATORS", "CompiledEvaluator", "DataSupport", "Evaluator", "LogVariance", "OutputGuard",
           "TracedEvaluator",
           "compile_expression", "constant_offsets", "flat_constants", "members_with_constants"]
