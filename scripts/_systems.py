"""Textbook dynamical systems as small gymnasium envs, for scripts/new_initial_conditions.py.

Each is an ODE ``ds/dt = f(s, u)`` with one bounded action ``a`` in [-1, 1] entering as
``u = forcing * a`` (a weak forcing that the laws must also capture), integrated by RK4 (10
substeps per step of ``dt``). The observation is the state; the reward is 0 (the model learns the
dynamics only). ``reset(options={"start": s})`` starts from a given state; else from the system's
training start, jittered by 5 % of its scale.

The suite spans four fields, from several textbooks; parameters and starts are this suite's own:
- ``[S]`` Strogatz, *Nonlinear Dynamics and Chaos* (2nd ed., 2015);
- ``[M]`` Murray, *Mathematical Biology I* (3rd ed., 2002);
- ``[K]`` Khalil, *Nonlinear Systems* (3rd ed., 2002);
- ``[T]`` Taylor, *Classical Mechanics* (2005);
- ``[E]`` Epstein & Pojman, *An Introduction to Nonlinear Chemical Dynamics* (1998);
- ``[A]`` Alon, *An Introduction to Systems Biology* (2nd ed., 2019);
- ``[D]`` Dayan & Abbott, *Theoretical Neuroscience* (2001);
- ``[B]`` Bird, Stewart & Lightfoot, *Transport Phenomena* (2nd ed., 2002).

``law`` says which kind of law a system has (``polynomial``, ``trigonometric``, ``rational``,
``exponential``, ``logarithmic``, ``power``), so that the summary can count the laws beyond
mechanics apart. Chaotic systems are scored over ``horizon`` steps of a few Lyapunov times (the
largest exponent ``lyapunov``, per unit time, is the literature's for these parameters); every
other system over the training trajectory's length. ``note`` says where a multistable system's
new start lies in another basin than its data.

The six systems first listed (``pendulum`` to ``brusselator``) are the suite of release 1.0,
unchanged.
"""
from typing import Any, Callable, Dict, NamedTuple, Optional, Sequence

import gymnasium as gym
import numpy as np


class System(NamedTuple):
    """One textbook system: ``f(s, u)``, its starts, forcing scale and step, and what it is."""

    f: Callable[[np.ndarray, float], np.ndarray]
    train_start: Sequence[float]
    new_start: Sequence[float]
    forcing: float
    dt: float
    field: str  # physics, chemistry, biology or chaos
    law: str  # the kind of law: polynomial, trigonometric, rational, exponential, logarithmic, power
    source: str
    lyapunov: Optional[float] = None  # chaotic systems: the largest Lyapunov exponent (1 / time)
    note: str = ""


def _lyapunov_steps(system: System, times: float = 3.0) -> int:
    return int(round(times / (system.lyapunov * system.dt)))


exp, log, sin, cos, cbrt = np.exp, np.log, np.sin, np.cos, np.cbrt

SYSTEMS: Dict[str, System] = {
    # ------------------------------------------------------------------ release 1.0's six
    "pendulum": System(lambda s, u: np.array([s[1], -9.81 * sin(s[0]) - 0.2 * s[1] + u]),
                       [0.5, 0.0], [2.0, 0.0], 1.0, 0.05, "physics", "trigonometric", "[T] 4.7",
                       note="small swings in the data, a large one from the new start"),
    "van_der_pol": System(lambda s, u: np.array([s[1], (1 - s[0] ** 2) * s[1] - s[0] + u]),
                          [0.5, 0.0], [3.0, 2.0], 0.5, 0.05, "physics", "polynomial", "[S] 7.5",
                          note="from inside the limit cycle, and from far outside it"),
    "duffing": System(lambda s, u: np.array([s[1], -0.1 * s[1] + s[0] - s[0] ** 3 + u]),
                      [1.2, 0.0], [-1.8, 1.0], 0.3, 0.05, "physics", "polynomial", "[S] 7.6",
                      note="multistable: the data stay in the right well; from the new start, in the left well, the "
                           "orbit crosses both and settles in the right one"),
    "lotka_volterra": System(lambda s, u: np.array([s[0] * (1.0 - 0.5 * s[1]) + u, s[1] * (0.25 * s[0] - 0.75)]),
                             [3.5, 2.0], [6.0, 3.5], 0.1, 0.1, "biology", "polynomial", "[M] 3.1"),
    "spring": System(lambda s, u: np.array([s[1], -4.0 * s[0] - 0.3 * s[1] + u]),
                     [1.0, 0.0], [3.0, -4.0], 1.0, 0.05, "physics", "polynomial", "[T] 5.4",
                     note="a law that extrapolates trivially, the control case"),
    "brusselator": System(lambda s, u: np.array([1.0 + s[0] ** 2 * s[1] - 4.0 * s[0] + u, 3.0 * s[0] - s[0] ** 2 * s[1]]),
                          [1.0, 2.5], [3.0, 1.0], 0.1, 0.05, "chemistry", "polynomial", "[S] 7.3 ex."),
    # ------------------------------------------------------------------ physics
    # Fall with quadratic drag (x down, v down): terminal speed 14; the new start falls faster than that.
    "falling_drag": System(lambda s, u: np.array([s[1], 9.81 - 0.05 * s[1] ** 2 + u]),
                           [0.0, 0.0], [0.0, 30.0], 0.5, 0.05, "physics", "polynomial", "[T] 2.4"),
    # Projectile with linear drag, velocities only.
    "projectile_drag": System(lambda s, u: np.array([-0.4 * s[0] + u, -9.81 - 0.4 * s[1]]),
                              [5.0, 10.0], [-12.0, 30.0], 0.5, 0.05, "physics", "polynomial", "[T] 2.2"),
    # Series RLC circuit, charge and current, driven by the voltage u.
    "rlc_circuit": System(lambda s, u: np.array([s[1], (u - 0.5 * s[1] - s[0] / 0.25) / 1.0]),
                          [0.5, 0.0], [-2.0, 3.0], 1.0, 0.05, "physics", "polynomial", "[K] 1.2.1"),
    # Radial motion in a central 1/r^2 force with angular momentum 1: bound orbits, a wider one from the new start.
    "kepler_radial": System(lambda s, u: np.array([s[1], 1.0 / s[0] ** 3 - 2.0 / s[0] ** 2 + u]),
                            [0.6, 0.0], [0.4, 0.5], 0.05, 0.05, "physics", "rational", "[T] 8.4"),
    # A charge between two fixed like charges at -2 and +2 (a dipole-like rational field), with damping.
    "charge_between_charges": System(
        lambda s, u: np.array([s[1], 1.0 / (2.0 + s[0]) ** 2 - 1.0 / (2.0 - s[0]) ** 2 - 0.1 * s[1] + u]),
        [0.3, 0.0], [0.8, 0.5], 0.05, 0.1, "physics", "rational", "[T] 4.9 ex."),
    # Euler's equations of a torque-free rigid body (I = 1, 2, 3), a torque u on the first axis.
    "euler_rigid_body": System(
        lambda s, u: np.array([(2.0 - 3.0) / 1.0 * s[1] * s[2] + u, (3.0 - 1.0) / 2.0 * s[2] * s[0],
                               (1.0 - 2.0) / 3.0 * s[0] * s[1]]),
        [0.3, 1.0, 0.3], [1.0, -1.5, 0.8], 0.05, 0.05, "physics", "polynomial", "[T] 10.9"),
    # A damped Morse oscillator (a diatomic bond): an exponential force, a near-dissociating swing from the new start.
    "morse": System(lambda s, u: np.array([s[1], 2.0 * (exp(-2.0 * s[0]) - exp(-s[0])) - 0.1 * s[1] + u]),
                    [0.3, 0.0], [-0.4, 0.8], 0.1, 0.1, "physics", "exponential", "[T] 5.1 ex."),
    # A rocket burning fuel at a constant rate: v' = c k / m, mass and velocity.
    "rocket": System(lambda s, u: np.array([-0.5 + 0.1 * u, 2.0 * 0.5 / s[0] - 1.0]),
                     [10.0, 0.0], [7.0, 5.0], 1.0, 0.05, "physics", "rational", "[T] 3.2"),
    # A body cooling by radiation to surroundings at 1 (Stefan-Boltzmann, scaled), heated by u.
    "radiative_cooling": System(lambda s, u: np.array([-0.2 * (s[0] ** 4 - 1.0) + u]),
                                [1.5], [3.0], 0.3, 0.05, "physics", "polynomial", "[B] 16.5"),
    # An RC circuit with a diode (Shockley's law) in parallel, driven by the source voltage 1 + u.
    "diode_rc": System(lambda s, u: np.array([(1.0 + u - s[0]) - 0.01 * (exp(s[0] / 0.3) - 1.0)]),
                       [0.2], [1.2], 0.5, 0.05, "physics", "exponential", "[K] 1.2.2"),
    # Strogatz's glider: speed and flight-path angle under drag D = 0.2.
    "glider": System(lambda s, u: np.array([-sin(s[1]) - 0.2 * s[0] ** 2 + u, (s[0] ** 2 - cos(s[1])) / s[0]]),
                     [1.2, 0.0], [2.5, -0.5], 0.05, 0.05, "physics", "rational", "[S] 6.5.14"),
    # ------------------------------------------------------------------ chemistry
    # A + B <-> C by mass action (k1 = 1, k2 = 0.3), A fed by u.
    "mass_action": System(lambda s, u: np.array([-s[0] * s[1] + 0.3 * s[2] + u, -s[0] * s[1] + 0.3 * s[2],
                                                 s[0] * s[1] - 0.3 * s[2]]),
                          [1.0, 0.8, 0.1], [3.0, 2.5, 0.0], 0.05, 0.05, "chemistry", "polynomial", "[E] 2.1"),
    # Michaelis-Menten kinetics: substrate and product, substrate fed at 0.1 (1 + u).
    "michaelis_menten": System(lambda s, u: np.array([0.1 * (1 + u) - 1.5 * s[0] / (0.8 + s[0]), 1.5 * s[0] / (0.8 + s[0])]),
                               [2.0, 0.0], [8.0, 1.0], 0.5, 0.05, "chemistry", "rational", "[A] 2.4"),
    # Sel'kov's model of glycolysis (a = 0.08, b = 0.6): a limit cycle.
    "selkov": System(lambda s, u: np.array([-s[0] + 0.08 * s[1] + s[0] ** 2 * s[1] + u,
                                            0.6 - 0.08 * s[1] - s[0] ** 2 * s[1]]),
                     [0.6, 1.2], [2.0, 0.5], 0.05, 0.1, "chemistry", "polynomial", "[S] 7.3.2"),
    # Lengyel-Epstein model of the CIMA reaction (a = 10, b = 4): rational rates, a limit cycle.
    "lengyel_epstein": System(lambda s, u: np.array([10.0 - s[0] - 4.0 * s[0] * s[1] / (1 + s[0] ** 2) + u,
                                                     4.0 * s[0] * (1 - s[1] / (1 + s[0] ** 2))]),
                              [2.0, 5.0], [4.0, 10.0], 0.5, 0.02, "chemistry", "rational", "[S] 8.3"),
    # Tyson's two-variable Oregonator (eps = 0.5, q = 0.1, f = 1): rational.
    "oregonator": System(lambda s, u: np.array([(s[0] * (1 - s[0]) - s[1] * (s[0] - 0.1) / (s[0] + 0.1)) / 0.5 + u,
                                                s[0] - s[1]]),
                         [0.3, 0.2], [0.8, 0.05], 0.05, 0.05, "chemistry", "rational", "[E] 5.4"),
    # A cooled exothermic reactor (CSTR, first order, Frank-Kamenetskii's exponential rate): conversion and
    # temperature rise, the coolant's temperature moved by u.
    "cstr_arrhenius": System(lambda s, u: np.array([-s[0] + 0.1 * (1 - s[0]) * exp(s[1] / (1 + s[1] / 20.0)),
                                                    -1.5 * s[1] + 0.8 * (1 - s[0]) * exp(s[1] / (1 + s[1] / 20.0)) + u]),
                             [0.1, 0.2], [0.3, 1.5], 0.1, 0.05, "chemistry", "exponential", "[E] 3.3 ex."),
    # A -> B -> C, first-order decay chain.
    "decay_chain": System(lambda s, u: np.array([-0.8 * s[0] + u, 0.8 * s[0] - 0.3 * s[1]]),
                          [1.0, 0.0], [4.0, 2.0], 0.1, 0.05, "chemistry", "polynomial", "[E] 2.1"),
    # Schlogl's bistable reaction: low and high steady states at 1 and 3, the threshold at 2.
    "schlogl": System(lambda s, u: np.array([-(s[0] - 1.0) * (s[0] - 2.0) * (s[0] - 3.0) + u]),
                      [2.4], [1.6], 0.1, 0.05, "chemistry", "polynomial", "[E] 12.2",
                      note="multistable: the data rise to the high state (3); the new start lies in the low state's "
                           "basin (below 2)"),
    # ------------------------------------------------------------------ biology and ecology
    "logistic": System(lambda s, u: np.array([0.8 * s[0] * (1 - s[0] / 10.0) + u]),
                       [1.0], [18.0], 0.1, 0.05, "biology", "polynomial", "[M] 1.1"),
    # Gompertz growth of a tumour: x log(K / x), K = 10.
    "gompertz": System(lambda s, u: np.array([0.5 * s[0] * log(10.0 / s[0]) + u]),
                       [1.0], [25.0], 0.05, 0.05, "biology", "logarithmic", "[M] 1.1 ex."),
    # Logistic growth with a strong Allee effect (threshold 2, capacity 10).
    "allee": System(lambda s, u: np.array([0.1 * s[0] * (s[0] / 2.0 - 1) * (1 - s[0] / 10.0) + u]),
                    [3.0], [1.5], 0.05, 0.05, "biology", "polynomial", "[M] 1.1 ex.",
                    note="multistable: the data grow towards the capacity; the new start lies below the Allee "
                         "threshold, in extinction's basin"),
    # The spruce budworm (Ludwig, Jones and Holling), r = 0.5, k = 8: logistic growth, rational predation.
    "spruce_budworm": System(lambda s, u: np.array([0.5 * s[0] * (1 - s[0] / 8.0) - s[0] ** 2 / (1 + s[0] ** 2) + u]),
                             [0.5], [6.0], 0.02, 0.1, "biology", "rational", "[S] 3.7",
                             note="multistable: the data settle at the refuge (about 0.6); the new start lies in the "
                                  "outbreak's basin"),
    # Rosenzweig-MacArthur predator and prey (Holling type II): rational.
    "rosenzweig_macarthur": System(lambda s, u: np.array([s[0] * (1 - s[0] / 6.0) - s[0] * s[1] / (1 + s[0]) + u * s[0],
                                                          0.5 * s[0] * s[1] / (1 + s[0]) - 0.2 * s[1]]),
                                   [2.0, 1.0], [5.0, 3.0], 0.1, 0.1, "biology", "rational", "[M] 3.4"),
    # Lotka-Volterra competition (rabbits and sheep): two stable coexistence-free states.
    "competition": System(lambda s, u: np.array([s[0] * (3 - s[0] - 2 * s[1] + u), s[1] * (2 - s[0] - s[1])]),
                          [2.0, 0.5], [0.5, 1.8], 0.1, 0.05, "biology", "polynomial", "[S] 6.4",
                          note="multistable: the data go to the rabbits' state (3, 0); the new start lies in the "
                               "sheep's basin (0, 2)"),
    # SIR epidemic (beta = 0.5, gamma = 0.1), fractions of the population; u moves the contact rate.
    "sir": System(lambda s, u: np.array([-(0.5 + u) * s[0] * s[1], (0.5 + u) * s[0] * s[1] - 0.1 * s[1]]),
                  [0.95, 0.05], [0.6, 0.01], 0.05, 0.2, "biology", "polynomial", "[M] 10.2"),
    # SEIR epidemic (beta = 0.8, sigma = 0.3, gamma = 0.2).
    "seir": System(lambda s, u: np.array([-(0.8 + u) * s[0] * s[2], (0.8 + u) * s[0] * s[2] - 0.3 * s[1],
                                          0.3 * s[1] - 0.2 * s[2]]),
                   [0.95, 0.03, 0.02], [0.7, 0.0, 0.01], 0.05, 0.2, "biology", "polynomial", "[M] 10.3"),
    # Gardner's genetic toggle switch (alpha = 4, n = 2): two repressors, rational (Hill) rates.
    "toggle_switch": System(lambda s, u: np.array([4.0 / (1 + s[1] ** 2) - s[0] + u, 4.0 / (1 + s[0] ** 2) - s[1]]),
                            [2.0, 1.0], [0.5, 3.0], 0.1, 0.05, "biology", "rational", "[A] 6.6 ex.",
                            note="multistable: the data settle with the first gene on; the new start lies in the "
                                 "basin where the second is on"),
    # Elowitz's repressilator, protein-only (alpha = 10, n = 3): a limit cycle of three rational rates.
    "repressilator": System(lambda s, u: np.array([10.0 / (1 + s[2] ** 3) - s[0] + u, 10.0 / (1 + s[0] ** 3) - s[1],
                                                   10.0 / (1 + s[1] ** 3) - s[2]]),
                            [1.0, 2.0, 3.0], [5.0, 0.5, 0.5], 0.2, 0.1, "biology", "rational", "[A] 6.7 ex."),
    # A chemostat with Monod growth: nutrient and bacteria.
    "chemostat": System(lambda s, u: np.array([0.3 * (4.0 - s[0]) - 1.0 / 0.5 * s[0] * s[1] / (1.0 + s[0]),
                                               s[0] * s[1] / (1.0 + s[0]) - (0.3 + u) * s[1]]),
                        [3.0, 0.2], [0.5, 2.0], 0.03, 0.2, "biology", "rational", "[M] 6.6 ex."),
    # Von Bertalanffy growth: anabolism as the surface (w^(2/3)), catabolism as the mass.
    "von_bertalanffy": System(lambda s, u: np.array([2.0 * cbrt(s[0]) ** 2 - 0.5 * s[0] + u]),
                              [1.0], [100.0], 0.1, 0.1, "biology", "power", "[M] 1.1 ex."),
    # The FitzHugh-Nagumo neuron: a relaxation oscillation, driven by the current 0.5 + u.
    "fitzhugh_nagumo": System(lambda s, u: np.array([s[0] - s[0] ** 3 / 3 - s[1] + 0.5 + u,
                                                     0.08 * (s[0] + 0.7 - 0.8 * s[1])]),
                              [0.0, 0.0], [2.0, 1.5], 0.1, 0.2, "biology", "polynomial", "[D] 7.5 ex."),
    # Wilson-Cowan excitatory and inhibitory populations: logistic sigmoids 1 / (1 + exp(-x)).
    "wilson_cowan": System(lambda s, u: np.array([-s[0] + 1 / (1 + exp(-(10 * s[0] - 10 * s[1] + 1.0 + u))),
                                                  (-s[1] + 1 / (1 + exp(-(10 * s[0] - 2 * s[1] - 3.0)))) / 2.0]),
                           [0.3, 0.2], [0.9, 0.9], 1.0, 0.1, "biology", "exponential", "[D] 7.5"),
    # ------------------------------------------------------------------ chaos
    "lorenz": System(lambda s, u: np.array([10 * (s[1] - s[0]) + u, s[0] * (28 - s[2]) - s[1],
                                            s[0] * s[1] - 8 / 3 * s[2]]),
                     [1.0, 1.0, 20.0], [-8.0, 8.0, 30.0], 1.0, 0.02, "chaos", "polynomial", "[S] 9.2", lyapunov=0.906),
    "rossler": System(lambda s, u: np.array([-s[1] - s[2] + u, s[0] + 0.2 * s[1], 0.2 + s[2] * (s[0] - 5.7)]),
                      [1.0, 1.0, 0.0], [-6.0, 4.0, 0.5], 0.1, 0.2, "chaos", "polynomial", "[S] 12.3", lyapunov=0.0714),
    # Thomas' cyclically symmetric attractor (b = 0.18).
    "thomas": System(lambda s, u: np.array([sin(s[1]) - 0.18 * s[0] + u, sin(s[2]) - 0.18 * s[1],
                                            sin(s[0]) - 0.18 * s[2]]),
                     [0.5, 1.0, 1.5], [-2.5, 3.0, 0.0], 0.05, 0.5, "chaos", "trigonometric",
                     "Thomas, Int. J. Bifurcation Chaos 9 (1999)", lyapunov=0.05),
}


def horizon(name: str, steps: int) -> int:
    """The steps a rollout of system ``name`` is scored over: a few (3) Lyapunov times for a
    chaotic system, at most ``steps``, the training trajectory's length; ``steps`` otherwise."""
    system = SYSTEMS[name]
    return steps if system.lyapunov is None else min(steps, _lyapunov_steps(system))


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
        spec = SYSTEMS[system]
        self.f, self.forcing, self.dt = spec.f, spec.forcing, spec.dt
        self.train_start, self.new_start = np.array(spec.train_start, float), np.array(spec.new_start, float)
        self.max_episode_steps = int(max_episode_steps)
        n = len(self.train_start)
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


if __name__ == "__main__":  # the names to sweep: `measure.system=$(python scripts/_systems.py)`, `... six` for
    import sys  # release 1.0's six, `... beyond` for the rational, exponential and logarithmic laws

    beyond = {"rational", "exponential", "logarithmic"}
    which = sys.argv[1:]
    names = (list(SYSTEMS)[:6] if which == ["six"] else [n for n, s in SYSTEMS.items() if s.law in beyond]
             if which == ["beyond"] else list(SYSTEMS))
    print(",".join(names))
