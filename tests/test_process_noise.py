"""ProcessNoise refuses environments whose internal state is not their observation."""
import gymnasium as gym
import numpy as np
import omegaconf
import pytest

from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.envs import ObservationNoise, ProcessNoise, Toy1DEnv, make_env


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


def test_observation_noise_is_in_what_the_agent_sees_and_not_in_the_dynamics():
    cfg = omegaconf.OmegaConf.create({"seed": 0, "overrides": {
        "env": "gym___MountainCarContinuous-v0", "term_fn": "no_termination", "observation_noise": [0.01, 0.001]}})
    env, *_ = make_env(cfg)
    clean = gym.make("MountainCarContinuous-v0")
    obs, _ = env.reset(seed=3)
    clean_obs, _ = clean.reset(seed=3)
    seen, true = [obs], [clean_obs]
    for _ in range(300):
        seen.append(env.step([0.5])[0])
        true.append(clean.step([0.5])[0])
    error = np.array(seen) - np.array(true)  # the same trajectory, seen through the noise
    np.testing.assert_allclose(error.std(axis=0), [0.01, 0.001], rtol=0.15)
    assert abs(error.mean(axis=0)).max() < 3e-3 and np.array(seen).dtype == np.float32
    with pytest.raises(ConfigError, match=r"overrides.observation_noise must be one number >= 0 or 2 of them"):
        make_env(omegaconf.OmegaConf.merge(cfg, {"overrides": {"observation_noise": [0.1, 0.1, 0.1]}}))



def _noise_series(env, steps=400):
    """Process noise and sensor noise of the toy at zero actions: the toy stays where the process
    noise moved it, so ``true[t + 1] - true[t]`` is a step's process noise and ``seen[t] - true[t]``
    the sensor's."""
    true, seen = [], []
    obs, _ = env.reset()
    for _ in range(steps):
        seen.append(float(obs[0]))
        true.append(float(env.unwrapped._state[0]))
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    true, seen = np.array(true), np.array(seen)
    return np.diff(true), seen - true


def _largest_lagged_correlation(a, b, lags=3):
    """max |corr(a[t], b[t + lag])| over lags in [-lags, lags]: about 1 where one series is a
    shifted copy of the other; for ~400 independent draws below 0.2 (4 standard errors)."""
    n = min(len(a), len(b)) - 2 * lags
    return max(abs(np.corrcoef(a[lags:lags + n], b[lags + lag:lags + lag + n])[0, 1]) for lag in range(-lags, lags + 1))


def _noisy_toy(seed=None):
    return ObservationNoise(ProcessNoise(Toy1DEnv(max_episode_steps=10_000), 0.01, seed=seed), 0.01, seed=seed)


@pytest.mark.parametrize("reseed", [False, True])
def test_process_and_sensor_noise_are_independent(reseed):
    # Both seeded alike, from a config's one seed (make_env) or by reset(seed=...): each wrapper
    # draws from a stream of its own, so neither series is a shifted copy of the other.
    env = _noisy_toy(seed=7)
    if reseed:
        env.reset(seed=7)
    process, sensor = _noise_series(env)
    assert process.std() > 0.005 and sensor.std() > 0.005
    assert _largest_lagged_correlation(process, sensor) < 0.2


def test_noise_streams_repeat_for_a_seed_and_never_meet_another_seeds():
    def series(seed):
        env = _noisy_toy()
        env.reset(seed=seed)
        return _noise_series(env)

    first, again = series(3), series(3)
    np.testing.assert_array_equal(first[0], again[0])
    np.testing.assert_array_equal(first[1], again[1])
    for other in series(2), series(4):  # neighbouring seeds, whose streams were once shifted copies
        for mine in first:
            assert all(_largest_lagged_correlation(mine, theirs) < 0.2 for theirs in other)
