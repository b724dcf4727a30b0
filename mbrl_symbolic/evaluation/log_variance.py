"""A probabilistic ensemble's noise: ``[member][output]`` log-variance expressions, evaluated and
bounded to the guard's band."""
from typing import List, Optional, Sequence

import torch

from mbrl_symbolic.expression import Expression

from .guard import OutputGuard
from .support import DataSupport
from .traced import TracedEvaluator


class LogVariance:
    """The log-variance expressions of an ensemble's noise models, with their own constants.

    Values are kept inside ``[log(1e-16 w^2), log(w^2)]``, ``w`` the guard band's width per
    output; NaN becomes the top of that range (the most uncertain).

    Args:
        members (sequence of sequences of Expression): ``members[m][o]``.
        device (torch.device): where the constants live.
        support (DataSupport, optional): each member's epistemic variance beyond its data, added
            to the noise model's variance.
    """

    def __init__(self, members: Sequence[Sequence[Expression]], device: torch.device,
                 support: Optional[DataSupport] = None):
        self.evaluator = TracedEvaluator(members)
        self.constants = torch.tensor(self.evaluator.initial_constants, dtype=torch.float64, device=device)
        self.support = support

    @property
    def members(self) -> List[List[Expression]]:
        return self.evaluator.members

    def to(self, device: torch.device) -> "LogVariance":
        self.constants = self.constants.to(device)
        if self.support is not None:
            self.support.to(device)
        return self

    def member(self, m: int, x: torch.Tensor, guard: OutputGuard) -> torch.Tensor:
        """Member ``m``'s log-variances on ``x`` (B, in): (B, out)."""
        logvar = self.evaluator.member(m, x, self.constants)
        if self.support is not None:
            logvar = self._with(logvar, self.support.variance(m, x))
        return self.bounded(logvar, guard)

    def routed(self, members: Sequence[int], x: torch.Tensor, positions: torch.Tensor, guard: OutputGuard
               ) -> torch.Tensor:
        logvar = self.evaluator.routed(members, x, self.constants, positions)
        if self.support is not None:
            logvar = self._with(logvar, self.support.routed(members, x, positions))
        return self.bounded(logvar, guard)

    @staticmethod
    def _with(logvar: torch.Tensor, epistemic: torch.Tensor) -> torch.Tensor:
        # log(exp(a) + b), exact where b is 0 (inside a member's data) and without overflow.
        return torch.logaddexp(logvar, torch.log(epistemic.to(logvar.dtype)))

    @staticmethod
    def bounded(logvar: torch.Tensor, guard: OutputGuard) -> torch.Tensor:
        width = (guard.output_high - guard.output_low).clamp(1e-150, 1e150)
        low, high = torch.log(1e-16 * width**2).to(logvar.dtype), torch.log(width**2).to(logvar.dtype)
        return torch.clamp(torch.where(torch.isnan(logvar), high, logvar), low, high)
