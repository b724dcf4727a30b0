"""MBRL-lib's env factory with clear errors for the envs the mbrl wheel cannot build."""
import pathlib
import warnings
from types import ModuleType
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import gymnasium as gym
import hydra.utils
import numpy as np
import omegaconf
from gymnasium.envs.registration import get_env_id, parse_env_id

from mbrl_symbolic.checks import ConfigError

from . import termination_fns
from .observation_noise import ObservationNoise
from .process_noise import ProcessNoise
from .registration import SWIMMER_V4_ID


def box(low: Sequence[float], high: Sequence[float], shape: Sequence[int]) -> gym.spaces.Box:
    """``gymnasium.spaces.Box`` from the plain lists MBRL-lib's configs hold (for MBPO's SAC).

    Args:
        low, high (sequence of float): the bounds, broadcast to ``shape``.
        shape (sequence of int): the space's shape.
    """
    return gym.spaces.Box(np.asarray(low, np.float32), np.asarray(high, np.float32), shape=tuple(shape))


def make_env(cfg: omegaconf.DictConfig) -> Tuple[gym.Env, Callable, Optional[Callable]]:
    """MBRL-lib's ``EnvHandler.make_env(cfg)``: the env, its termination and its reward function.

    The mbrl 0.2.0 wheel on PyPI leaves out ``mbrl/env/assets/`` (the MuJoCo models of
    ``pets_halfcheetah``, ``pets_pusher`` and ``pets_reacher``); asking for one of those envs then
    fails deep inside gymnasium. Upstream's ``mbpo_halfcheetah`` names a mujoco-py env (``-v2``),
    and gymnasium 1.x refuses every v2/v3 MuJoCo id and, on mujoco >= 3, ``Pusher-v4``. Both
    raise a ``ConfigError`` that names the problem and the fix (for an id gymnasium refuses: the
    newer versions of the same env that build here, e.g. ``-v5`` and ``-v4``). ``gym___Swimmer-v4``
    builds :data:`SWIMMER_V4_ID` (gymnasium 0.29's cannot load on MuJoCo 3; see ``envs/mujoco_v4.py``).
    ``overrides.term_fn`` may also name a function of :mod:`mbrl_symbolic.envs.termination_fns`
    (e.g. ``inverted_double_pendulum``) or be a dotted path to the user's own. With
    ``overrides.process_noise`` or ``overrides.observation_noise`` (one standard deviation, or one
    per observation dimension) the env is wrapped in :class:`ProcessNoise` (noise in the dynamics)
    or :class:`ObservationNoise` (noise in what the agent sees), or both.
    """
    env, term_fn, reward_fn = _make_env(cfg)
    for key, wrapper in (("process_noise", ProcessNoise), ("observation_noise", ObservationNoise)):
        sigma = omegaconf.OmegaConf.select(cfg, f"overrides.{key}", default=None)
        if sigma is not None:
            sigma = omegaconf.OmegaConf.to_container(sigma) if isinstance(sigma, omegaconf.ListConfig) else sigma
            env = wrapper(env, sigma, seed=cfg.get("seed"))
    return env, term_fn, reward_fn


def _functions(module: ModuleType) -> Dict[str, Callable]:
    return {name: f for name, f in vars(module).items()
            if callable(f) and getattr(f, "__module__", None) == module.__name__ and not name.startswith("_")}


def termination_function(name: str) -> Callable:
    """``overrides.term_fn``: a function of ``mbrl.env.termination_fns``, else of
    :mod:`mbrl_symbolic.envs.termination_fns`, else a dotted import path to the user's own
    (``my_package.module.function``).

    Raises:
        ConfigError: for a name that is none of these.
    """
    import mbrl.env.termination_fns

    modules = (mbrl.env.termination_fns, termination_fns)
    for module in modules:
        found = _functions(module).get(name)
        if found is not None:
            return found
    if "." in name:
        try:
            return hydra.utils.get_method(name)
        except (ImportError, ValueError):
            pass  # named below with the choices
    known = ", ".join(sorted(n for module in modules for n in _functions(module)))
    raise ConfigError(f"overrides.term_fn={name!r} is not a termination function: use one of {known}, or a "
                      "dotted path to your own, e.g. overrides.term_fn=my_package.module.function, "
                      "(act (B, A), next_obs (B, O)) -> done (B, 1)")


# What a user choosing between the MuJoCo envs' versions needs to know (docs/stack.md).
_VERSION_NOTES = {
    5: " (gymnasium >= 1.0; some envs' observations and rewards differ from v4's)",
    4: " (the observation and action spaces of v2/v3; the version of the numbers in docs/notes/results_log.md)",
}


def _newer_ids_that_build(name: str) -> List[str]:
    """The ids of the newer versions of ``gym___<id>``'s env that gymnasium builds here, newest first."""
    namespace, env_name, version = parse_env_id(name.split("___", 1)[1])
    versions = sorted({spec.version for spec in gym.envs.registry.values() if spec.namespace == namespace
                       and spec.name == env_name and spec.version is not None and spec.version > (version or 0)},
                      reverse=True)
    found = []
    for newer in versions:
        env_id = get_env_id(namespace, env_name, newer)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # v4's deprecation on gymnasium 1.x: it is named anyway
            try:
                gym.make(env_id).close()
            except Exception:  # whatever stops it from building here, it is no fix
                continue
        found.append(env_id)
    return found


def _make_env(cfg: omegaconf.DictConfig) -> Tuple[gym.Env, Callable, Optional[Callable]]:
    import mbrl.env
    import mbrl.env.termination_fns
    import mbrl.util.env

    requested = str(cfg.overrides.get("env"))
    if cfg.overrides.get("env_cfg") is None and requested == "gym___Swimmer-v4":
        # A new config: the caller's keeps the name the user gave.
        cfg = omegaconf.OmegaConf.merge(cfg, {"overrides": {"env": f"gym___{SWIMMER_V4_ID}"}})
    name = str(cfg.overrides.get("term_fn", "no_termination"))
    term_fn = termination_function(name)
    if term_fn is not getattr(mbrl.env.termination_fns, name, None):
        # MBRL-lib looks the name up in its own module only; the env it builds is the same.
        cfg = omegaconf.OmegaConf.merge(cfg, {"overrides": {"term_fn": "no_termination"}})
    try:
        env, _, reward_fn = mbrl.util.env.EnvHandler.make_env(cfg)
        return env, term_fn, reward_fn
    except (ImportError, gym.error.DependencyNotInstalled) as error:
        # gymnasium's refusals of ids this stack cannot build: the mujoco-py v2/v3 envs (0.29:
        # DependencyNotInstalled; 1.x: an ImportError naming gymnasium-robotics) and, on 1.x with
        # mujoco >= 3, Pusher-v4. A newer version of the same env that builds is the fix.
        newer = _newer_ids_that_build(requested) if requested.startswith("gym___") else []
        if not newer:
            raise
        choices = " or ".join(f"overrides.env=gym___{i}" + _VERSION_NOTES.get(parse_env_id(i)[2], "") for i in newer)
        raise ConfigError(f"overrides.env={requested!r} does not build with gymnasium {gym.__version__}: "
                          f"{str(error).rstrip('.')}. "
                          f"Use the same env in a version that builds here: {choices}.") from error
    except OSError as error:
        assets = pathlib.Path(mbrl.env.__file__).parent / "assets"
        if not any(str(path) in str(error) for path in (assets, assets.resolve())):  # a symlinked venv
            raise
        raise ConfigError(
            f"overrides.env={cfg.overrides.env!r} needs a MuJoCo model from {assets}, which the mbrl "
            f"0.2.0 wheel on PyPI does not ship ({error}). Install MBRL-lib from a source checkout, "
            "which has that folder: git clone --branch v0.2.0 https://github.com/facebookresearch/mbrl-lib "
            "&& pip install --no-deps -e ./mbrl-lib; or pick an env the wheel can build, e.g. "
            "overrides=pets_hopper, pets_inv_pendulum or pets_cartpole."
        ) from error
