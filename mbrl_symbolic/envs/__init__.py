"""Environments shipped with the plugin, registered with gymnasium on import, and the env factory."""
import pathlib
from typing import Callable, Optional, Tuple

import gymnasium as gym
import numpy as np
import omegaconf

from mbrl_symbolic.checks import ConfigError

from .noise import ProcessNoise
from .toy_1d import Toy1DEnv, toy_1d_reward

TOY_1D_ID = "mbrl_symbolic/Toy1D-v0"

if TOY_1D_ID not in gym.registry:
    gym.register(id=TOY_1D_ID, entry_point="mbrl_symbolic.envs.toy_1d:Toy1DEnv", max_episode_steps=10)


def box(low, high, shape) -> gym.spaces.Box:
    """``gymnasium.spaces.Box`` from the plain lists MBRL-lib's configs hold (for MBPO's SAC)."""
    return gym.spaces.Box(np.asarray(low, np.float32), np.asarray(high, np.float32), shape=tuple(shape))


def make_env(cfg: omegaconf.DictConfig) -> Tuple[gym.Env, Callable, Optional[Callable]]:
    """MBRL-lib's ``EnvHandler.make_env(cfg)``: the env, its termination and its reward function.

    The mbrl 0.2.0 wheel on PyPI leaves out ``mbrl/env/assets/`` (the MuJoCo models of
    ``pets_halfcheetah``, ``pets_pusher`` and ``pets_reacher``); asking for one of those envs then
    fails deep inside gymnasium. Upstream's ``mbpo_halfcheetah`` names a mujoco-py env (``-v2``).
    Both raise a ``ConfigError`` that names the problem and the fix. With
    ``overrides.process_noise`` (one standard deviation, or one per observation dimension) the env
    is wrapped in :class:`ProcessNoise`.
    """
    env, term_fn, reward_fn = _make_env(cfg)
    sigma = omegaconf.OmegaConf.select(cfg, "overrides.process_noise", default=None)
    if sigma is not None:
        sigma = omegaconf.OmegaConf.to_container(sigma) if isinstance(sigma, omegaconf.ListConfig) else sigma
        env = ProcessNoise(env, sigma, seed=cfg.get("seed"))
    return env, term_fn, reward_fn


def _make_env(cfg: omegaconf.DictConfig) -> Tuple[gym.Env, Callable, Optional[Callable]]:
    import mbrl.env
    import mbrl.util.env

    try:
        return mbrl.util.env.EnvHandler.make_env(cfg)
    except gym.error.DependencyNotInstalled as error:
        if "mujoco_py" not in str(error):
            raise
        raise ConfigError(
            f"overrides.env={cfg.overrides.env!r} is a mujoco-py env, and mujoco-py does not build on "
            "this stack. Use the same env on the mujoco bindings: the same name with -v4, e.g. "
            "overrides.env=gym___HalfCheetah-v4 (same observation and action spaces)."
        ) from error
    except OSError as error:
        assets = pathlib.Path(mbrl.env.__file__).parent / "assets"
        if str(assets) not in str(error):
            raise
        raise ConfigError(
            f"overrides.env={cfg.overrides.env!r} needs a MuJoCo model from {assets}, which the mbrl "
            f"0.2.0 wheel on PyPI does not ship ({error}). Install MBRL-lib from a source checkout, "
            "which has that folder: git clone --branch v0.2.0 https://github.com/facebookresearch/mbrl-lib "
            "&& pip install --no-deps -e ./mbrl-lib; or pick an env the wheel can build, e.g. "
            "overrides=pets_hopper, pets_inv_pendulum or pets_cartpole."
        ) from error


__all__ = ["TOY_1D_ID", "ProcessNoise", "Toy1DEnv", "box", "make_env", "toy_1d_reward"]
