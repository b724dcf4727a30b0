"""Environments shipped with the plugin, registered with gymnasium on import."""
import gymnasium as gym
import numpy as np

from .toy_1d import Toy1DEnv, toy_1d_reward

TOY_1D_ID = "mbrl_symbolic/Toy1D-v0"

if TOY_1D_ID not in gym.registry:
    gym.register(id=TOY_1D_ID, entry_point="mbrl_symbolic.envs.toy_1d:Toy1DEnv", max_episode_steps=10)


def box(low, high, shape) -> gym.spaces.Box:
    """``gymnasium.spaces.Box`` from the plain lists MBRL-lib's configs hold (for MBPO's SAC)."""
    return gym.spaces.Box(np.asarray(low, np.float32), np.asarray(high, np.float32), shape=tuple(shape))


__all__ = ["TOY_1D_ID", "Toy1DEnv", "box", "toy_1d_reward"]
