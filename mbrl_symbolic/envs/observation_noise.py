"""Sensor noise for experiments: Gaussian noise on every observation, not on the state."""
from typing import Optional, Sequence, Union

import gymnasium as gym
import numpy as np

from .process_noise import noise_generator, standard_deviations

_STREAM = "mbrl_symbolic.envs.ObservationNoise"


class ObservationNoise(gym.ObservationWrapper):
    """Adds ``N(0, sigma^2)`` to every observation the agent receives (at reset and after every
    step) while the environment goes on from its true state, as a noisy sensor does. A model then
    learns from noisy inputs and targets, so one-step fits of its constants are biased towards
    the noise, which open-loop fits (``dynamics_model.multistep``) average out. Works for any env
    with a flat ``Box`` observation (unlike :class:`~mbrl_symbolic.envs.ProcessNoise`, which needs
    the state).

    Args:
        env (gym.Env): the environment, observations of shape ``(obs_size,)``.
        sigma (float or sequence of float): the noise's standard deviation, per observation
            dimension (``obs_size`` of them) or one for all.
        seed (int, optional): seeds the noise (``reset(seed=...)`` reseeds it too).
    """

    def __init__(self, env: gym.Env, sigma: Union[float, Sequence[float]], seed: Optional[int] = None):
        super().__init__(env)
        self.sigma = standard_deviations(sigma, env.observation_space.shape[0], "overrides.observation_noise")
        self._rng = noise_generator(seed, _STREAM)

    def reset(self, *, seed: Optional[int] = None, options=None):
        if seed is not None:
            self._rng = noise_generator(seed, _STREAM)
        # MBRL-lib's own envs take no `options`: pass it only when there is one.
        obs, info = self.env.reset(seed=seed, **({} if options is None else {"options": options}))
        return self.observation(obs), info

    def observation(self, observation: np.ndarray) -> np.ndarray:
        noisy = np.asarray(observation, dtype=np.float64) + self.sigma * self._rng.standard_normal(self.sigma.shape)
        return noisy.astype(np.asarray(observation).dtype)
