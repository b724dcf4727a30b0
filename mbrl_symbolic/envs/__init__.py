"""Environments shipped with the plugin and MBRL-lib's env factory with clear errors.

The names below are imported on first use: gymnasium imports this package from its own
``import gymnasium`` (to run :func:`register_envs`), when neither gymnasium nor anything this
package's modules import may be complete yet.
"""
import importlib
from typing import Any, List

_EXPORTS = {
    "TOY_1D_ID": "registration",
    "SWIMMER_V4_ID": "registration",
    "register_envs": "registration",
    "ObservationNoise": "observation_noise",
    "ProcessNoise": "process_noise",
    "Toy1DEnv": "toy_1d",
    "toy_1d_reward": "toy_1d",
    "Toy1DOptimalReturn": "toy_1d",
    "box": "factory",
    "make_env": "factory",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'mbrl_symbolic.envs' has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)


def __dir__() -> List[str]:
    return sorted(list(globals()) + __all__)
