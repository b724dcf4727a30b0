"""Evaluating an ensemble's expressions on tensors: the protocol and its implementations."""
from .base import Evaluator
from .guard import OutputGuard
from .traced import TracedEvaluator, compile_expression

__all__ = ["Evaluator", "OutputGuard", "TracedEvaluator", "compile_expression"]
