"""Process noise for experiments: Gaussian noise added to the state after every step."""
from typing import Any, Optional, Sequence, Union

import gymnasium as gym
import numpy as np

from mbrl_symbolic.checks import ConfigError


class ProcessNoise(gym.Wrapper):
    """Adds ``N(0, sigma^2)`` to the next state of every step, so the dynamics become stochastic:
    the noisy state is what the agent observes and where the environment goes on from.

    Works for environments whose observation is their state: a ``state`` (or ``_state``) array
    as in classic control, MBRL-lib's CartPole and the toy MDP, or a MuJoCo environment whose
    observation is ``[qpos, qvel]`` (``set_state``), e.g. InvertedPendulum.

    Args:
        env (gym.Env): the environment.
        sigma (float or sequence of float): the noise's standard deviation, per observation
            dimension or one for all.
        seed (int, optional): seeds the noise (``reset(seed=...)`` reseeds it too).
    """

    def __init__(self, env: gym.Env, sigma: Union[float, Sequence[float]], seed: Optional[int] = None):
        super().__init__(env)
        size = env.observation_space.shape[0]
        sigma = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (size,)).copy() if np.ndim(sigma) == 0 \
            else np.asarray(sigma, dtype=np.float64)
        if sigma.shape != (size,) or not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
            raise ConfigError(f"overrides.process_noise must be one number >= 0 or {size} of them, got {sigma.tolist()}.")
        self.sigma = sigma
        self._set = self._setter(env.unwrapped, size)
        self._rng = np.random.default_rng(seed)

    @staticmethod
    def _setter(env: Any, size: int):
        model = getattr(env, "model", None)
        if callable(getattr(env, "set_state", None)) and model is not None and model.nq + model.nv == size:
            return lambda obs: env.set_state(obs[: model.nq], obs[model.nq:])
        for name in ("state", "_state"):  # None until the first reset
            if hasattr(env, name) and getattr(env, name) is None or np.shape(getattr(env, name, None)) == (size,):
                return lambda obs: setattr(env, name, np.asarray(obs, dtype=np.float64))
        raise ConfigError(f"overrides.process_noise: {type(env).__name__} does not expose its state as its observation "
                          "(a `state` array, or MuJoCo's [qpos, qvel]), so noise cannot enter its dynamics.")

    def reset(self, *, seed: Optional[int] = None, options=None):
        if seed is not None:
            self._rng = np.random.default_rng(seed + 1)
        # MBRL-lib's own envs take no `options`: pass it only when there is one.
        return self.env.reset(seed=seed, **({} if options is None else {"options": options}))

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        noisy = (np.asarray(obs, dtype=np.float64) + self.sigma * self._rng.standard_normal(self.sigma.shape))
        self._set(noisy)
        return noisy.astype(np.asarray(obs).dtype), reward, terminated, truncated, info
