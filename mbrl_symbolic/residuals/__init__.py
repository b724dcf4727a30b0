"""Residual members: a learned correction of what each member's laws leave on its rows, kept per
output only where held-out rows show it helps. The protocol (:mod:`.base`), one file per learner
(:mod:`.mlp`), the per-member judge and fade (:mod:`.members`) and the evaluator that adds them to
the laws (:mod:`.evaluator`)."""
from .base import DEFAULT_LEARNER, Fitted, ResidualCfg, ResidualFunction, ResidualLearner, build_learner
from .evaluator import WithResiduals
from .members import Residuals, fit_member_residuals, fit_residuals
from .mlp import MemberMLPs, MLPLearner

__all__ = ["DEFAULT_LEARNER", "Fitted", "MLPLearner", "MemberMLPs", "ResidualCfg", "ResidualFunction", "ResidualLearner",
           "Residuals", "WithResiduals", "build_learner", "fit_member_residuals", "fit_residuals"]
