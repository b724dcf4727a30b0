"""Where each member's data end: the box of the inputs a member was fitted on, and a variance that
is zero inside it and grows with the distance beyond, as a Gaussian process's variance grows away
from its data. The model no longer adds it to its noise (release 1.0 removed `noise.epistemic`,
which helped on no system measured); it is the support box that a learned part of a member can
fade with beyond the data."""
from typing import Sequence

import numpy as np
import torch


class DataSupport:
    """Each member's box of fitted inputs and its share of an output's prior variance beyond it.

    Beyond the box, ``d^2 = sum_j (excess_j / scale_j)^2`` with ``excess_j`` how far input ``j``
    lies outside ``[low_j, high_j]`` and ``scale_j`` that input's standard deviation in the
    member's rows; the epistemic variance of output ``o`` is ``prior_o * (1 - exp(-d^2 / 2))``
    (an RBF kernel's prior variance ``prior_o`` less what one data point at the box's edge
    explains). Inside the box the law is trusted (0): a box does not see holes between the rows.

    Args:
        low, high, scale: (E, D) per member and input.
        prior: (out,) each output's prior variance (``noise.epistemic`` times its target variance).
        device: where the tensors live.
    """

    def __init__(self, low: Sequence[Sequence[float]], high: Sequence[Sequence[float]],
                 scale: Sequence[Sequence[float]], prior: Sequence[float], device: torch.device):
        self.low, self.high, self.scale, self.prior = (
            torch.as_tensor(np.asarray(v, dtype=np.float64), device=device) for v in (low, high, scale, prior))

    @staticmethod
    def of(inputs: Sequence[np.ndarray], targets: np.ndarray, epistemic: float, device: torch.device
           ) -> "DataSupport":
        """The support of members fitted on ``inputs[m]`` (N_m, D), finite, with every member's
        targets ``targets`` (N, out) for the prior variance."""
        std = [x.std(axis=0) for x in inputs]
        return DataSupport([x.min(axis=0) for x in inputs], [x.max(axis=0) for x in inputs],
                           [np.where(s > 1e-12, s, 1.0) for s in std], epistemic * targets.var(axis=0), device)

    def to(self, device: torch.device) -> "DataSupport":
        self.low, self.high, self.scale, self.prior = (v.to(device) for v in (self.low, self.high, self.scale,
                                                                                self.prior))
        return self

    def variance(self, m: int, x: torch.Tensor) -> torch.Tensor:
        """Member ``m``'s epistemic variance on rows ``x`` (B, D): (B, out)."""
        return self._variance(x, self.low[m], self.high[m], self.scale[m])

    def routed(self, members: Sequence[int], x: torch.Tensor, positions: torch.Tensor) -> torch.Tensor:
        """Row ``i``'s epistemic variance under member ``members[positions[i]]``: (B, out)."""
        index = torch.as_tensor(list(members), device=x.device)[positions]
        return self._variance(x, self.low[index], self.high[index], self.scale[index])

    def _variance(self, x: torch.Tensor, low: torch.Tensor, high: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        x = x.to(torch.float64)
        excess = torch.clamp(torch.maximum(low - x, x - high), min=0.0) / scale
        share = -torch.expm1(-0.5 * (excess**2).sum(dim=-1, keepdim=True))
        return share * self.prior

    def to_json(self) -> dict:
        return {name: getattr(self, name).cpu().tolist() for name in ("low", "high", "scale", "prior")}

    @staticmethod
    def from_json(doc: dict, device: torch.device) -> "DataSupport":
        return DataSupport(doc["low"], doc["high"], doc["scale"], doc["prior"], device)
