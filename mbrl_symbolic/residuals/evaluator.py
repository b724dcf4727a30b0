"""Laws plus residuals behind the evaluator protocol, so that every prediction path (the trainer's
scores, each propagation method, the planner's batches) sees the same model."""
from typing import Optional, Sequence

import torch

from mbrl_symbolic.evaluation import Evaluator, OutputGuard

from .members import Residuals


class WithResiduals(Evaluator):
    """``laws`` (any :class:`Evaluator`) plus ``residuals`` on every output; the laws' own fast
    path (the compiled planner's) computes their part, unguarded, and the guard applies to the sum.

    Args:
        laws: the ensemble's expressions.
        residuals: what is added to them.
    """

    def __init__(self, laws: Evaluator, residuals: Residuals):
        self.__dict__.update(members=laws.members, n_inputs=laws.n_inputs, n_outputs=laws.n_outputs,
                             initial_constants=laws.initial_constants, n_constants=laws.n_constants)
        self.laws, self.residuals = laws, residuals

    @property
    def build_seconds(self) -> Optional[float]:
        """The compiled laws' build time (None if they have no compiled path or it was not built)."""
        return getattr(self.laws, "build_seconds", None)

    def member(self, m: int, x: torch.Tensor, constants: torch.Tensor) -> torch.Tensor:
        return self.laws.member(m, x, constants) + self.residuals.member(m, x)

    def routed(self, members: Sequence[int], x: torch.Tensor, constants: torch.Tensor, positions: torch.Tensor,
               guard: Optional[OutputGuard] = None) -> torch.Tensor:
        out = self.laws.routed(members, x, constants, positions) + self.residuals.routed(members, x, positions)
        return out if guard is None else guard(out)
