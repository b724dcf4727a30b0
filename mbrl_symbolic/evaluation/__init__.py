"""Evaluating an ensemble's expressions on tensors: the protocol (:mod:`.base`), the traced torch
path (:mod:`.traced`), the compiled planner path (:mod:`.compiled`) and the output guard."""
from .base import Evaluator
from .compiled import CompiledEvaluator
from .guard import OutputGuard
from .noise import LogVariance
from .traced import TracedEvaluator, compile_expression

EVALUATORS = {"compiled": CompiledEvaluator, "torch": TracedEvaluator}

__all__ = ["EVALUATORS", "CompiledEvaluator", "Evaluator", "LogVariance", "OutputGuard", "TracedEvaluator", "compile_expression"]
