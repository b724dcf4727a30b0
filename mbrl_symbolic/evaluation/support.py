"""Where each member's data end: the box of the inputs a member was fitted on, and a weight that is
1 inside it and falls with the distance beyond, as a Gaussian kernel does away from its data. A
learned part of a member (a residual) is multiplied by it, so that beyond the data the laws carry
the model alone."""
from typing import Sequence

import numpy as np
import torch


class DataSupport:
    """Each member's box of fitted inputs and how much a learned part counts at a row.

    Beyond the box, ``d^2 = sum_j (excess_j / scale_j)^2`` with ``excess_j`` how far input ``j``
    lies outside ``[low_j, high_j]`` and ``scale_j`` that input's standard deviation in the
    member's rows; the weight is ``exp(-d^2 / 2)``, 1 inside the box (a box does not see holes
    between the rows).

    Args:
        low, high, scale: (E, D) per member and input.
        device: where the tensors live.
    """

    def __init__(self, low: Sequence[Sequence[float]], high: Sequence[Sequence[float]],
                 scale: Sequence[Sequence[float]], device: torch.device):
        self.low, self.high, self.scale = (
            torch.as_tensor(np.asarray(v, dtype=np.float64), device=device) for v in (low, high, scale))

    @staticmethod
    def of(inputs: Sequence[np.ndarray], device: torch.device) -> "DataSupport":
        """The support of members fitted on ``inputs[m]`` (N_m, D), finite."""
        std = [x.std(axis=0) for x in inputs]
        return DataSupport([x.min(axis=0) for x in inputs], [x.max(axis=0) for x in inputs],
                           [np.where(s > 1e-12, s, 1.0) for s in std], device)

    def to(self, device: torch.device) -> "DataSupport":
        self.low, self.high, self.scale = (v.to(device) for v in (self.low, self.high, self.scale))
        return self

    def weight(self, m: int, x: torch.Tensor) -> torch.Tensor:
        """Member ``m``'s weight on rows ``x`` (B, D): (B, 1), in ``x``'s dtype."""
        x64 = x.to(torch.float64)
        excess = torch.clamp(torch.maximum(self.low[m] - x64, x64 - self.high[m]), min=0.0) / self.scale[m]
        return torch.exp(-0.5 * (excess ** 2).sum(dim=-1, keepdim=True)).to(x.dtype)

    def to_json(self) -> dict:
        return {name: getattr(self, name).cpu().tolist() for name in ("low", "high", "scale")}
