"""MBRL-lib's propagation methods over the elites of a symbolic ensemble."""
from typing import Optional, Sequence, Tuple

import torch

from mbrl_symbolic.evaluation import Evaluator, LogVariance, OutputGuard

METHODS = (None, "random_model", "fixed_model", "expectation")


def propagate(method: str, evaluator: Evaluator, noise: Optional[LogVariance], elites: Sequence[int], x: torch.Tensor,
              constants: torch.Tensor, guard: OutputGuard, positions: Optional[torch.Tensor]
              ) -> Tuple[torch.Tensor, Optional[torch.Tensor]]:
    """``(mean, logvar)`` of rows ``x`` (B, in), each (B, out), ``logvar`` None without ``noise``:
    ``expectation`` averages the elites (with noise, the moments of their mixture), the others route
    row i through elite ``elites[positions[i]]``."""
    if x.ndim != 2:
        raise ValueError(f"propagation {method!r} needs (B, in) input, got {tuple(x.shape)}.")
    if method == "expectation":
        means = torch.stack([evaluator.member(m, x, constants) for m in elites])
        if noise is None:
            return guard(means.mean(dim=0)), None
        variances = torch.stack([noise.member(m, x, guard) for m in elites]).exp()
        # The moments of the elites' mixture: mean of variances plus variance of means.
        total = variances.mean(dim=0) + means.var(dim=0, unbiased=False)
        return guard(means.mean(dim=0)), LogVariance.bounded(torch.log(total), guard)
    if positions is None:
        raise ValueError("propagation_method='fixed_model' needs the propagation_indices of reset_1d().")
    if positions.shape != (x.shape[0],) or positions.dtype.is_floating_point:
        raise ValueError(f"propagation_indices must be integers of shape ({x.shape[0]},), "
                         f"got {positions.dtype} of shape {tuple(positions.shape)}.")
    if positions.numel() and not (0 <= positions.min() and positions.max() < len(elites)):
        raise ValueError(f"propagation_indices must lie in [0, {len(elites)}) (positions among the "
                         "elites); sample them with reset_1d() after the last training round.")
    mean = evaluator.routed(elites, x, constants, positions, guard)
    return mean, None if noise is None else noise.routed(elites, x, positions, guard)



def every_member(evaluator: Evaluator, noise: Optional[LogVariance], x: torch.Tensor, constants: torch.Tensor,
                 guard: OutputGuard) -> Tuple[torch.Tensor, Optional[torch.Tensor]]:
    """``(mean, logvar)`` of every member, each (E, B, out), on rows ``x`` (B, in) or, member by
    member, (E, B, in); ``logvar`` None without ``noise``."""
    rows = [x[m] if x.ndim == 3 else x for m in range(len(evaluator.members))]
    mean = guard(torch.stack([evaluator.member(m, r, constants) for m, r in enumerate(rows)]))
    if noise is None:
        return mean, None
    return mean, torch.stack([noise.member(m, r, guard) for m, r in enumerate(rows)])
