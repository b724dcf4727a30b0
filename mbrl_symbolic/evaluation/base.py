"""The evaluator protocol: how an ensemble's ``[member][output]`` expressions become tensors."""
import abc
from typing import List, Optional, Sequence

import torch

from mbrl_symbolic.expression import Expression

from .constants import flat_constants
from .guard import OutputGuard


class Evaluator(abc.ABC):
    """Evaluates fixed ``[member][output]`` expressions for a flat constant vector.

    The expressions' constants, member by member and output by output in prefix order, form one
    flat vector of length ``n_constants``; it is passed to every call (the ensemble owns it as an
    ``nn.Parameter``), so outputs are differentiable in inputs and constants alike.

    Args:
        members (sequence of sequences of Expression): ``members[m][o]``, all over the same inputs.
    """

    def __init__(self, members: Sequence[Sequence[Expression]]):
        self.members = [list(row) for row in members]
        self.n_inputs = self.members[0][0].n_inputs
        self.n_outputs = len(self.members[0])
        self.initial_constants: List[float] = flat_constants(self.members)
        self.n_constants = len(self.initial_constants)

    @abc.abstractmethod
    def member(self, m: int, x: torch.Tensor, constants: torch.Tensor) -> torch.Tensor:
        """Member ``m`` on rows ``x`` of shape (B, n_inputs): outputs of shape (B, n_outputs)."""

    def routed(self, members: Sequence[int], x: torch.Tensor, constants: torch.Tensor, positions: torch.Tensor,
               guard: Optional[OutputGuard] = None) -> torch.Tensor:
        """Row ``i`` of ``x`` (B, n_inputs) through member ``members[positions[i]]``, then through
        ``guard`` if given: (B, n_outputs). On the CPU by :meth:`routed_by_rows`; on other
        devices by :meth:`routed_by_gather`, which needs no host sync."""
        route = self.routed_by_rows if x.device.type == "cpu" else self.routed_by_gather
        out = route(members, x, constants, positions)
        return out if guard is None else guard(out)

    def routed_by_rows(self, members: Sequence[int], x: torch.Tensor, constants: torch.Tensor,
                       positions: torch.Tensor) -> torch.Tensor:
        """Unguarded :meth:`routed`, each member on its own rows of ``x`` (B, n_inputs), gathered
        by index (the host reads which rows those are): (B, n_outputs)."""
        out = x.new_zeros(x.shape[0], self.n_outputs)
        for k, m in enumerate(members):
            rows = (positions == k).nonzero().squeeze(1)
            if rows.numel():
                out = out.index_copy(0, rows, self.member(m, x[rows], constants))
        return out

    def routed_by_gather(self, members: Sequence[int], x: torch.Tensor, constants: torch.Tensor,
                         positions: torch.Tensor) -> torch.Tensor:
        """Unguarded :meth:`routed`, every member on every row of ``x`` (B, n_inputs), then one
        gather picks each row's: (B, n_outputs). Nothing is read back to the host, so on an
        accelerator the work stays queued; it works on any device (the tests run it on the CPU)."""
        every = torch.stack([self.member(m, x, constants) for m in members])  # (len(members), B, n_outputs)
        index = positions.to(x.device).view(1, -1, 1).expand(1, x.shape[0], self.n_outputs)
        return every.gather(0, index).squeeze(0)
