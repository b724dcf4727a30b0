"""The toy 1-D MDP: dynamics, reward, bounds, seeding and gymnasium registration (how the plugin
registers it on each gymnasium: tests/test_stack.py)."""
import gymnasium as gym
import numpy as np
import pytest

import mbrl_symbolic
from mbrl_symbolic.envs import Toy1DEnv, Toy1DOptimalReturn, toy_1d_reward


def test_spaces():
    env = Toy1DEnv()
    assert env.observation_space.shape == (1,)
    assert env.action_space.shape == (1,)
    assert env.action_space.low[0] == -1.0 and env.action_space.high[0] == 1.0


def test_dynamics_reward_and_ten_step_episodes():
    env = Toy1DEnv()
    obs, _ = env.reset(seed=3)
    assert -1.0 <= obs[0] <= 1.0
    s = float(obs[0])
    for t in range(10):
        a = np.array([0.7 if t % 2 else -0.4], dtype=np.float32)
        obs, r, terminated, truncated, _ = env.step(a)
        s = s + float(a[0])
        assert obs[0] == pytest.approx(s, abs=1e-5)
        assert r == pytest.approx(np.cos(2 * np.pi * s) * np.exp(abs(s) / 3), rel=1e-6)
        assert not terminated
        assert truncated == (t == 9)


def test_actions_are_clipped_and_bad_actions_rejected():
    env = Toy1DEnv()
    obs, _ = env.reset(seed=0)
    nxt, *_ = env.step(np.array([5.0]))
    assert nxt[0] == pytest.approx(obs[0] + 1.0, abs=1e-6)
    with pytest.raises(ValueError, match="one finite action"):
        env.step(np.array([np.nan]))


def test_seeding_is_reproducible():
    a, b = Toy1DEnv(), Toy1DEnv()
    assert a.reset(seed=11)[0] == b.reset(seed=11)[0]
    assert a.reset(seed=11)[0] != a.reset(seed=12)[0]


def test_reward_has_integer_optima():
    assert toy_1d_reward(np.array([2.0]))[0] == pytest.approx(np.exp(2 / 3))
    assert toy_1d_reward(np.array([2.5]))[0] == pytest.approx(-np.exp(2.5 / 3))


def test_registered_with_gymnasium():
    env = gym.make(mbrl_symbolic.TOY_1D_ID)
    obs, _ = env.reset(seed=0)
    steps, done = 0, False
    while not done:
        obs, _, term, trunc, _ = env.step(env.action_space.sample())
        steps += 1
        done = term or trunc
    assert steps == 10


@pytest.mark.parametrize("s0", [0.3, -1.0, 0.0])
def test_the_optimal_return_is_exact(s0):
    """s_k = s0 + (k steps of at most 1) can reach any point of [s0 - k, s0 + k] at step k, and the
    best point of every such window lies on one feasible path (the farthest integer plus the same
    small offset): the optimum is the sum of the windows' maxima, found here by a dense scan,
    independently of the dynamic program."""
    scan = sum(toy_1d_reward(np.linspace(s0 - k, s0 + k, 400_001)).max() for k in range(1, 11))
    # On a grid of step h the maxima, flat to second order, are missed by at most (2 pi h)^2 / 2.
    assert Toy1DOptimalReturn(horizon=10, h=1e-3, reach=12)(s0) == pytest.approx(scan, rel=2e-5)


def test_the_optimal_return_refuses_starts_beyond_its_grid():
    optimum = Toy1DOptimalReturn(horizon=10, h=1e-2)
    assert optimum(2.0) > optimum(0.0)  # rewards grow away from 0
    with pytest.raises(ValueError, match="enlarge reach"):
        optimum(2.5)
