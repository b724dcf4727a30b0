"""Termination functions for gymnasium MuJoCo envs that ``mbrl.env.termination_fns`` lacks, in its
convention: ``(act (B, A), next_obs (B, O)) -> done (B, 1)`` bool tensors, computed from the
observation alone, so that PETS's model rollouts end where the env would end an episode.
``overrides.term_fn=<name>`` finds them after MBRL-lib's own (:func:`mbrl_symbolic.envs.make_env`)."""
import torch

# InvertedDoublePendulum-v4 and -v5 end when the tip is at height 1 or below. Both poles are 0.6 long
# (inverted_double_pendulum.xml), so the tip's height is 0.6 (cos q1 + cos(q1 + q2)).
POLE_LENGTH = 0.6
TIP_HEIGHT_LIMIT = 1.0


def inverted_double_pendulum(act: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
    """InvertedDoublePendulum-v4's and -v5's termination: observation ``[x, sin q1, sin q2, cos q1,
    cos q2, velocities (3), constraint forces (3; v5 keeps 1)]`` (B, 11; v5: B, 9); done (B, 1)
    where the tip is at height 1 or below or any value is not finite."""
    sin1, sin2, cos1, cos2 = next_obs[:, 1], next_obs[:, 2], next_obs[:, 3], next_obs[:, 4]
    height = POLE_LENGTH * (cos1 + cos1 * cos2 - sin1 * sin2)
    return (~torch.isfinite(next_obs).all(-1) | (height <= TIP_HEIGHT_LIMIT))[:, None]
