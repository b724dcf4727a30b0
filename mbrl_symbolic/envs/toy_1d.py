"""The one-dimensional MDP of the paper's illustrating example (its Eq. 3)."""
from typing import Any, Dict, Optional, Tuple

import gymnasium as gym
import numpy as np


def toy_1d_reward(next_state: np.ndarray) -> np.ndarray:
    """``r = cos(2 pi s') exp(|s'| / 3)``: local optima at every integer, growing away from 0.

    Args:
        next_state (np.ndarray): positions ``s'``, any shape.

    Returns:
        np.ndarray: the rewards, the same shape.
    """
    return np.cos(2.0 * np.pi * next_state) * np.exp(np.abs(next_state) / 3.0)


class Toy1DOptimalReturn:
    """The exact optimal return of a ``horizon``-step episode of :class:`Toy1DEnv` from a start
    state, by dynamic programming on a grid of step ``h`` over ``[-reach, reach]``.

    ``V_k(s) = max_{|s' - s| <= 1} r(s') + V_{k-1}(s')``; the max over the window is a sliding
    maximum over the grid, so the table costs one pass per step, once, and a query is one window.
    On the grid the reward's maxima, flat to second order, are missed by at most
    ``(2 pi h)^2 / 2`` relative to their value.

    Args:
        horizon (int): steps per episode (the env's ``max_episode_steps``, 10 in the paper).
        h (float): the grid step. Defaults to 1e-3.
        reach (float, optional): the grid's half-width; a start state ``s0`` needs
            ``|s0| + horizon <= reach``. Defaults to ``horizon + 2`` (starts in [-2, 2]).
    """

    def __init__(self, horizon: int = 10, h: float = 1e-3, reach: Optional[float] = None):
        # Imported here, not at the top: gymnasium's make of the toy env imports this module.
        import scipy.ndimage

        if horizon < 1 or not h > 0:
            raise ValueError(f"horizon must be >= 1 and h > 0, got {horizon} and {h}.")
        self.horizon = int(horizon)
        self.reach = float(horizon + 2 if reach is None else reach)
        self.grid = np.arange(-round(self.reach / h), round(self.reach / h) + 1) * h
        window = round(1.0 / h)
        r = toy_1d_reward(self.grid)
        self._q = r.copy()  # r(s') + V_{k-1}(s') for the last step k = horizon
        for _ in range(self.horizon - 1):
            v = scipy.ndimage.maximum_filter1d(self._q, 2 * window + 1, mode="constant", cval=-np.inf)
            self._q = r + v

    def __call__(self, s0: float) -> float:
        """The optimal return from start state ``s0`` (a float), as a float."""
        if not abs(s0) + self.horizon <= self.reach:
            raise ValueError(f"start state {s0} reaches |s| = {abs(s0) + self.horizon}, beyond the grid's reach "
                             f"{self.reach}; enlarge reach.")
        lo, hi = np.searchsorted(self.grid, [s0 - 1.0, s0 + 1.0 + 1e-12])
        return float(self._q[lo:hi].max())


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
