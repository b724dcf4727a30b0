"""The one-dimensional MDP of the paper's illustrating example (its Eq. 3)."""
from typing import Any, Dict, Optional, Tuple

import gymnasium as gym
import numpy as np


def toy_1d_reward(next_state: np.ndarray) -> np.ndarray:
    """``r = cos(2 pi s') exp(|s'| / 3)``: local optima at every integer, growing away from 0."""
    return np.cos(2.0 * np.pi * next_state) * np.exp(np.abs(next_state) / 3.0)


class Toy1DEnv(gym.Env):
    """An agent moves on a line: ``s' = s + a`` with ``a`` in [-1, 1] and ``s0 ~ U[-1, 1]``.

    Observation: shape ``(1,)``, the position ``s`` (unbounded). Action: ``Box(-1, 1, (1,))``;
    actions outside the box are clipped. Reward: :func:`toy_1d_reward` of the next position. The
    episode never terminates; it is truncated after ``max_episode_steps`` steps (10 in the paper).

    Args:
        max_episode_steps (int): steps before ``truncated`` is returned. Defaults to 10.
    """

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(self, max_episode_steps: int = 10):
        if max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}.")
        self.max_episode_steps = int(max_episode_steps)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._state = np.zeros(1, dtype=np.float64)
        self._steps = 0

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        super().reset(seed=seed)
        self._state = self.np_random.uniform(-1.0, 1.0, size=1)
        self._steps = 0
        return self._state.astype(np.float32), {}

    def step(self, action: np.ndarray) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != (1,) or not np.all(np.isfinite(action)):
            raise ValueError(f"Toy1DEnv expects one finite action value, got {action!r}.")
        self._state = self._state + np.clip(action, -1.0, 1.0)
        self._steps += 1
        reward = float(toy_1d_reward(self._state)[0])
        truncated = self._steps >= self.max_episode_steps
        return self._state.astype(np.float32), reward, False, truncated, {}
