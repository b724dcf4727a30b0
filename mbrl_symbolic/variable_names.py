"""Names of the observation and action variables of environments the plugin can build, from each
environment's documentation, so that learned equations read ``theta_dot' = ...``, not ``obs_3' = ...``."""
import re
from typing import Dict, List, Optional, Tuple

# name (as in MBRL-lib's overrides.env, without a gym___ prefix or -vN suffix) -> (obs, act)
KNOWN: Dict[str, Tuple[List[str], List[str]]] = {
    # The plugin's own and MBRL-lib's.
    "toy_1d": (["s"], ["a"]),
    "cartpole_continuous": (["x", "x_dot", "theta", "theta_dot"], ["force"]),
    # gymnasium classic control.
    "CartPole": (["x", "x_dot", "theta", "theta_dot"], ["push"]),
    "MountainCar": (["position", "velocity"], ["push"]),
    "MountainCarContinuous": (["position", "velocity"], ["force"]),
    "Pendulum": (["cos_theta", "sin_theta", "theta_dot"], ["torque"]),
    "Acrobot": (["cos_theta1", "sin_theta1", "cos_theta2", "sin_theta2", "theta1_dot", "theta2_dot"], ["torque"]),
    # gymnasium MuJoCo: slider position, hinge angle, then their velocities.
    "InvertedPendulum": (["x", "theta", "x_dot", "theta_dot"], ["force"]),
}


def known_names(env: Optional[str]) -> Tuple[Optional[List[str]], Optional[List[str]]]:
    """The (observation, action) names of ``env`` (e.g. ``gym___InvertedPendulum-v4``), or
    ``(None, None)`` for an environment without a table entry."""
    if not env:
        return None, None
    base = re.sub(r"-v\d+$", "", str(env).removeprefix("gym___"))
    obs, act = KNOWN.get(base, (None, None))
    return (list(obs), list(act)) if obs is not None else (None, None)
