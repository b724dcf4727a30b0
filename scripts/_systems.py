"""Textbook dynamical systems as small gymnasium envs, for scripts/new_initial_conditions.py.

Each is an ODE ``ds/dt = f(s) + b u`` with one bounded action ``u`` in [-1, 1] (a weak forcing that
the laws must also capture), integrated by RK4 (10 substeps per step of ``dt``). The observation is
the state; the reward is 0 (the model learns the dynamics only). ``reset(options={"start": s})``
starts from a given state; else from the system's training start, jittered by 5 % of its scale.
"""
from typing import Any, Callable, Dict, Optional

import gymnasium as gym
import numpy as np

# name -> (f(s, u), training start, a new start farther out, forcing scale b, dt)
SYSTEMS: Dict[str, tuple] = {
    # Damped, driven pendulum: small swings in the data, a large one from the new start.
    "pendulum": (lambda s, u: np.array([s[1], -9.81 * np.sin(s[0]) - 0.2 * s[1] + u]), [0.5, 0.0], [2.0, 0.0], 1.0,
                 0.05),
    # Van der Pol oscillator (mu = 1): from inside the limit cycle, and from far outside it.
    "van_der_pol": (lambda s, u: np.array([s[1], (1 - s[0] ** 2) * s[1] - s[0] + u]), [0.5, 0.0], [3.0, 2.0], 0.5,
                    0.05),
    # Duffing double well: the data stay in one well, the new start crosses both.
    "duffing": (lambda s, u: np.array([s[1], -0.1 * s[1] + s[0] - s[0] ** 3 + u]), [1.2, 0.0], [-1.8, 1.0], 0.3,
                0.05),
    # Lotka-Volterra predator and prey: a small cycle, and a wide one.
    "lotka_volterra": (lambda s, u: np.array([s[0] * (1.0 - 0.5 * s[1]) + u, s[1] * (0.25 * s[0] - 0.75)]),
                       [3.5, 2.0], [6.0, 3.5], 0.1, 0.1),
    # Damped linear spring: a law that extrapolates trivially, the control case.
    "spring": (lambda s, u: np.array([s[1], -4.0 * s[0] - 0.3 * s[1] + u]), [1.0, 0.0], [3.0, -4.0], 1.0, 0.05),
    # Brusselator (a = 1, b = 3): a limit cycle reached from near its fixed point, and from outside.
    "brusselator": (lambda s, u: np.array([1.0 + s[0] ** 2 * s[1] - 4.0 * s[0] + u, 3.0 * s[0] - s[0] ** 2 * s[1]]),
                    [1.0, 2.5], [3.0, 1.0], 0.1, 0.05),
}


class ODEEnv(gym.Env):
    """One system of :data:`SYSTEMS` as an env of ``max_episode_steps`` steps.

    Args:
        system (str): its name.
        max_episode_steps (int): steps per episode.
    """

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(self, system: str, max_episode_steps: int = 200):
        if system not in SYSTEMS:
            raise ValueError(f"unknown system {system!r}; known: {', '.join(SYSTEMS)}")
        self.f, train_start, new_start, self.forcing, self.dt = SYSTEMS[system]
        self.train_start, self.new_start = np.array(train_start), np.array(new_start)
        self.max_episode_steps = int(max_episode_steps)
        n = len(train_start)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.state, self.steps = self.train_start.copy(), 0

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        start = (options or {}).get("start")
        if start is None:
            start = self.train_start * (1 + 0.05 * self.np_random.uniform(-1, 1, self.train_start.shape))
        self.state, self.steps = np.array(start, dtype=np.float64), 0
        return self.state.astype(np.float32), {}

    def step(self, action):
        u = self.forcing * float(np.clip(np.asarray(action).reshape(-1)[0], -1, 1))
        self.state = rk4(lambda s: self.f(s, u), self.state, self.dt)
        self.steps += 1
        return self.state.astype(np.float32), 0.0, False, self.steps >= self.max_episode_steps, {}


def rk4(f: Callable[[np.ndarray], np.ndarray], s: np.ndarray, dt: float, substeps: int = 10) -> np.ndarray:
    h = dt / substeps
    for _ in range(substeps):
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s
