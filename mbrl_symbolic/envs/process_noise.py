"""Process noise for experiments: Gaussian noise added to the state after every step."""
import zlib
from typing import Any, Optional, Sequence, Union

import gymnasium as gym
import numpy as np

from mbrl_symbolic.checks import ConfigError

_STATE_NAMES = ("state", "_state")
_STREAM = "mbrl_symbolic.envs.ProcessNoise"
_FIX = ("Use an env whose observation is its state (toy_1d, cartpole_continuous, gymnasium's CartPole or "
        "MountainCar, InvertedPendulum-v4), or leave overrides.process_noise unset.")


def noise_generator(seed: Optional[int], stream: str) -> np.random.Generator:
    """The random generator of one noise source, seeded with ``seed`` (None: fresh entropy).

    Every source gets a stream of its own for the same seed, named by ``stream``, so that one seed
    (a config's ``seed``, passed to every wrapper) gives independent noises; the stream is a
    spawn key of ``SeedSequence(seed)``, which gymnasium's own ``np_random`` for that seed (the
    env's start states) uses without one, and different seeds never share a stream.
    """
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(zlib.crc32(stream.encode()),)))


def standard_deviations(sigma: Union[float, Sequence[float]], size: int, key: str) -> np.ndarray:
    """``sigma`` as ``size`` standard deviations (one number is used for all); a ``ConfigError``
    that names ``key`` unless they are finite and >= 0."""
    sigma = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (size,)).copy() if np.ndim(sigma) == 0 \
        else np.asarray(sigma, dtype=np.float64)
    if sigma.shape != (size,) or not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
        raise ConfigError(f"{key} must be one number >= 0 or {size} of them, got {sigma.tolist()}.")
    return sigma


class ProcessNoise(gym.Wrapper):
    """Adds ``N(0, sigma^2)`` to the next state of every step, so the dynamics become stochastic:
    the noisy state is what the agent observes and where the environment goes on from.

    Works for environments whose observation is their state: a ``state`` (or ``_state``) array
    as in classic control, MBRL-lib's CartPole and the toy MDP, or a MuJoCo environment whose
    observation is ``[qpos, qvel]`` (``set_state``), e.g. InvertedPendulum. Others raise a
    ``ConfigError``: at construction when the state's shape is known, else (a ``state`` that is
    None until the first reset, as Acrobot's) at every reset, where the observation must equal
    the state.

    Args:
        env (gym.Env): the environment, observations of shape ``(obs_size,)``.
        sigma (float or sequence of float): the noise's standard deviation, per observation
            dimension (``obs_size`` of them) or one for all.
        seed (int, optional): seeds the noise (``reset(seed=...)`` reseeds it too).
    """

    def __init__(self, env: gym.Env, sigma: Union[float, Sequence[float]], seed: Optional[int] = None):
        super().__init__(env)
        size = env.observation_space.shape[0]
        self.sigma = standard_deviations(sigma, size, "overrides.process_noise")
        self._get, self._set = self._accessors(env.unwrapped, size)
        self._rng = noise_generator(seed, _STREAM)

    def _accessors(self, env: Any, size: int):
        """``(get, set)`` of the state as an array of shape ``(size,)``; ``get`` may give None
        before the first reset."""
        model = getattr(env, "model", None)
        if callable(getattr(env, "set_state", None)) and model is not None and model.nq + model.nv == size:
            return (lambda: np.concatenate([env.data.qpos, env.data.qvel]),
                    lambda obs: env.set_state(obs[: model.nq], obs[model.nq:]))
        for name in _STATE_NAMES:
            if not hasattr(env, name):
                continue
            state = getattr(env, name)
            if state is not None and np.shape(state) != (size,):
                raise self._refusal(state)
            return (lambda: getattr(env, name),
                    lambda obs: setattr(env, name, np.asarray(obs, dtype=np.float64)))
        raise ConfigError(f"overrides.process_noise: {self._name()} does not expose its state as its observation "
                          f"(a `state` array, or MuJoCo's [qpos, qvel]), so noise cannot enter its dynamics. {_FIX}")

    def _name(self) -> str:
        spec = getattr(self.env, "spec", None)
        kind = type(self.env.unwrapped).__name__
        return f"{spec.id} ({kind})" if spec is not None else kind

    def _refusal(self, state: Any) -> ConfigError:
        return ConfigError(
            f"overrides.process_noise: {self._name()} keeps a state of shape {np.shape(state)} that is not its "
            f"observation of shape {self.observation_space.shape}, so a noisy observation cannot be written back "
            f"as its state. {_FIX}")

    def reset(self, *, seed: Optional[int] = None, options=None):
        if seed is not None:
            self._rng = noise_generator(seed, _STREAM)
        # MBRL-lib's own envs take no `options`: pass it only when there is one.
        obs, info = self.env.reset(seed=seed, **({} if options is None else {"options": options}))
        state = self._get()
        # float32 observations of a float64 state agree to float32's precision.
        if np.shape(state) != np.shape(obs) or not np.allclose(state, obs, rtol=1e-5, atol=1e-6):
            raise self._refusal(state)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        noisy = (np.asarray(obs, dtype=np.float64) + self.sigma * self._rng.standard_normal(self.sigma.shape))
        self._set(noisy)
        return noisy.astype(np.asarray(obs).dtype), reward, terminated, truncated, info
