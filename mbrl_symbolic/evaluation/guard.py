"""The guard between an ensemble's expressions and the planner: no NaN, no inf, no runaway value."""
from typing import Optional

import numpy as np
import torch
from torch import nn


class OutputGuard(nn.Module):
    """Replaces non-finite predictions by a fallback value (counting them) and clips every
    prediction to a band around the training targets.

    Before the first :meth:`set_band` the band is the whole finite double range and the fallback 0.

    Args:
        out_size (int): number of outputs; predictions have shape (..., out_size).
        margin (float): the band is the targets' [low, high] widened by ``margin`` times its width
            on each side: by default far enough for any law that holds, close enough that no
            runaway value reaches the planner. An output whose law is a stand-in gets a narrower
            one (``residual.band_margin``, :meth:`set_band`).
    """

    def __init__(self, out_size: int, margin: float = 10.0):
        super().__init__()
        self.margin = float(margin)
        # The largest finite double, not inf, so that an unfitted model still saves as JSON.
        big = float(np.finfo(np.float64).max)
        self.register_buffer("output_low", torch.full((out_size,), -big, dtype=torch.float64))
        self.register_buffer("output_high", torch.full((out_size,), big, dtype=torch.float64))
        self.register_buffer("output_fallback", torch.zeros(out_size, dtype=torch.float64))
        self.register_buffer("nonfinite_outputs", torch.zeros((), dtype=torch.int64))

    def set_band(self, low: np.ndarray, high: np.ndarray, fallback: np.ndarray,
                 margin: Optional[np.ndarray] = None) -> None:
        """From per-output training-target minima, maxima and the fallback values, shape (out_size,);
        ``margin`` (out_size,), if given, replaces ``self.margin`` per output."""
        width = np.maximum(high - low, 1e-6 * np.maximum(1.0, np.abs(high)))
        margin = np.full(width.shape, self.margin) if margin is None else np.asarray(margin, dtype=np.float64)
        self.output_low.copy_(torch.from_numpy(low - margin * width))
        self.output_high.copy_(torch.from_numpy(high + margin * width))
        self.output_fallback.copy_(torch.from_numpy(fallback))

    def forward(self, y: torch.Tensor) -> torch.Tensor:
        bad = ~torch.isfinite(y)
        self.nonfinite_outputs += bad.sum()
        y = torch.where(bad, self.output_fallback.to(y.dtype), y)
        return torch.clamp(y, self.output_low.to(y.dtype), self.output_high.to(y.dtype))
