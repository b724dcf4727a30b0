"""The shapes a symbolic ensemble takes, checked with errors that say what was expected."""
from typing import Optional, Tuple

import numpy as np
import torch

from mbrl_symbolic.checks import ConfigError, check_number


def checked(x: torch.Tensor, in_size: int, members: int, *ndims: int) -> torch.Tensor:
    """``x`` itself when it is (B, in_size), or (E, B, in_size) with E = ``members`` (the ``ndims``
    given, both by default); else a ValueError naming the shapes it may have."""
    if x.ndim not in (ndims or (2, 3)) or x.shape[-1] != in_size:
        shapes = " or ".join(f"({'E, ' if n == 3 else ''}B, {in_size})" for n in (ndims or (2, 3)))
        raise ValueError(f"input must be {shapes}, got {tuple(x.shape)}.")
    if x.ndim == 3 and x.shape[0] != members:
        raise ValueError(f"3-D input must have {members} members first, got {x.shape[0]}.")
    return x


def checked_pair(model_in: torch.Tensor, target: Optional[torch.Tensor], in_size: int, out_size: int,
                 members: int) -> None:
    """Checks inputs as :func:`checked` and targets of the same leading shape with ``out_size`` columns."""
    if target is None:
        raise ValueError("SymbolicEnsemble needs a target tensor (it is trained through MBRL-lib's wrapper).")
    checked(model_in, in_size, members)
    if target.shape[:-1] != model_in.shape[:-1] or target.shape[-1] != out_size:
        raise ValueError(f"target must have shape {tuple(model_in.shape[:-1]) + (out_size,)}, "
                         f"got {tuple(target.shape)}.")


def members_rows(x: torch.Tensor, y: torch.Tensor, in_size: int, out_size: int, members: int
                 ) -> Tuple[np.ndarray, np.ndarray]:
    """Each member's inputs and targets as float64 arrays, (E, N, in) and (E, N, out); rows given
    once, (N, in) and (N, out), are every member's."""
    checked_pair(x, y, in_size, out_size, members)
    if x.ndim == 2:
        x, y = x.expand(members, *x.shape), y.expand(members, *y.shape)
    return x.detach().to("cpu", torch.float64).numpy(), y.detach().to("cpu", torch.float64).numpy()


def observation_size(in_size: int, out_size: int, members: int, learned_rewards: bool,
                     obs_process_fn: Optional[str]) -> int:
    """The observation outputs of MBRL-lib's ``[obs, act] -> [obs, reward?]`` layout; a
    :class:`ConfigError` when the sizes do not describe it."""
    for key, value in (("ensemble_size", members), ("in_size", in_size), ("out_size", out_size)):
        check_number(f"dynamics_model.{key}", value, low=1, integer=True)
    obs_size = out_size - int(learned_rewards)
    if obs_size < 1 or (obs_process_fn is None and obs_size >= in_size):
        raise ConfigError(
            f"in_size={in_size} and out_size={out_size} (learned_rewards={learned_rewards}) do not describe "
            "[obs, act] -> [obs, reward?]; leave in_size/out_size unset so MBRL-lib fills them from the env.")
    return obs_size
