"""ProcessNoise refuses environments whose internal state is not their observation."""
import gymnasium as gym
import numpy as np
import omegaconf
import pytest

from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.envs import ProcessNoise, make_env


def test_acrobot_is_refused_before_its_first_reset():
    # Acrobot's state is None until reset, then 4 angles and speeds; its observation is the
    # 6 numbers (cos, sin, cos, sin, two speeds) computed from them.
    env = ProcessNoise(gym.make("Acrobot-v1"), 0.01, seed=0)
    with pytest.raises(ConfigError, match=r"Acrobot-v1.*state of shape \(4,\).*observation of shape \(6,\)"):
        env.reset(seed=0)


def test_acrobot_is_refused_by_make_env():
    # MBRL-lib's make_env resets a seeded env, so the wrapper sees the state at construction.
    cfg = omegaconf.OmegaConf.create({"seed": 0, "overrides": {
        "env": "gym___Acrobot-v1", "term_fn": "no_termination", "process_noise": 0.01}})
    with pytest.raises(ConfigError, match=r"overrides.process_noise.*Acrobot-v1.*leave overrides.process_noise unset"):
        make_env(cfg)


def test_an_env_whose_state_is_none_before_reset_and_then_its_observation_is_kept():
    env = ProcessNoise(gym.make("CartPole-v1"), 0.001, seed=0)
    assert env.unwrapped.state is None
    obs, _ = env.reset(seed=0)
    noisy, *_ = env.step(1)
    np.testing.assert_allclose(env.unwrapped.state, noisy, rtol=1e-6)
