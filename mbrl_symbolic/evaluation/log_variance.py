"""A probabilistic ensemble's noise: ``[member][output]`` log-variance expressions, evaluated and
bounded to the guard's band."""
from typing import List, Sequence

import torch

from mbrl_symbolic.expression import Expression

from .guard import OutputGuard
from .traced import TracedEvaluator


class LogVariance:
    """The log-variance expressions of an ensemble's noise models, with their own constants.

    Values are kept inside ``[log(1e-16 w^2), log(w^2)]``, ``w`` the guard band's width per
    output; NaN becomes the top of that range (the most uncertain).

    Args:
        members (sequence of sequences of Expression): ``members[m][o]``.
        device (torch.device): where the constants live.
    """

    def __init__(self, members: Sequence[Sequence[Expression]], device: torch.device):
        self.evaluator = TracedEvaluator(members)
        self.constants = torch.tensor(self.evaluator.initial_constants, dtype=torch.float64, device=device)

    @property
    def members(self) -> List[List[Expression]]:
        return self.evaluator.members

    def to(self, device: torch.device) -> "LogVariance":
        self.constants = self.constants.to(device)
        return self

    def member(self, m: int, x: torch.Tensor, guard: OutputGuard) -> torch.Tensor:
        """Member ``m``'s log-variances on ``x`` (B, in): (B, out)."""
        return self.bounded(self.evaluator.member(m, x, self.constants), guard)

    def routed(self, members: Sequence[int], x: torch.Tensor, positions: torch.Tensor, guard: OutputGuard
               ) -> torch.Tensor:
        return self.bounded(self.evaluator.routed(members, x, self.constants, positions), guard)

    @staticmethod
    def bounded(logvar: torch.Tensor, guard: OutputGuard) -> torch.Tensor:
        width = (guard.output_high - guard.output_low).clamp(1e-150, 1e150)
        low, high = torch.log(1e-16 * width**2).to(logvar.dtype), torch.log(width**2).to(logvar.dtype)
        return torch.clamp(torch.where(torch.isnan(logvar), high, logvar), low, high)
