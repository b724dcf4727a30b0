"""The stack MBRL-lib 0.2.0 really runs on: a check at import time, and the small adaptations of
MBRL-lib 0.2.0 (written for gymnasium 0.26) that the plugin applies for newer gymnasium and torch."""
import importlib.abc
import importlib.util
import inspect
import sys
from importlib import metadata
from types import ModuleType
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from packaging.specifiers import SpecifierSet
from packaging.version import Version

# (distribution, the versions that work), checked in this order. gymnasium 0.29.1 and 1.x both run
# (1.x with the adaptations below); 0.26.3 (mbrl's pin) uses np.bool8, gone in numpy 2, and 0.27-0.29.0
# were never verified.
SUPPORTED: List[Tuple[str, str]] = [
    ("mbrl", ">=0.2.0,<0.3"),
    ("hydra-core", ">=1.3.2,<1.4"),
    ("omegaconf", ">=2.3.0,<2.4"),
    ("gymnasium", ">=0.29.1,<2"),
]

FIX = (
    "Install the supported stack next to mbrl-symbolic with\n"
    "    pip install --no-deps mbrl==0.2.0\n"
    "    pip install " + " ".join(f"'{dist}{spec}'" for dist, spec in SUPPORTED if dist != "mbrl") + "\n"
    "(mbrl's own pins, hydra-core==1.0.3, omegaconf<2.1 and gymnasium==0.26.3, do not work on Python 3.11), "
    "or run `make setup` in a clone of mbrl-symbolic."
)


class IncompatibleStackError(ImportError):
    """Raised when mbrl, hydra-core, omegaconf or gymnasium is missing or of a broken version."""


def check_stack() -> None:
    """Raises one :class:`IncompatibleStackError` listing every missing or unsupported package."""
    problems = []
    for dist, spec in SUPPORTED:
        try:
            found = Version(metadata.version(dist))
        except metadata.PackageNotFoundError:
            problems.append(f"{dist} is not installed")
            continue
        if not SpecifierSet(spec).contains(found, prereleases=True):
            problems.append(f"{dist} {found} is installed, mbrl-symbolic needs {dist}{spec}")
    if problems:
        raise IncompatibleStackError(
            "mbrl-symbolic cannot run on this environment: "
            + "; ".join(problems)
            + ".\n"
            + FIX
        )


def allow_mbrl_checkpoints() -> None:
    """Lets ``torch.load`` read the model files MBRL-lib 0.2.0 writes, under torch >= 2.6.

    ``GaussianMLP.save`` stores its elite indices as numpy integers (``ModelTrainer`` sets them
    from ``np.argsort``), and torch's ``weights_only`` default refuses numpy scalars, so
    ``GaussianMLP.load`` (and ``create_one_dim_tr_model(..., model_dir=...)``) fails on MBRL-lib's own
    files. This adds to torch's allowlist only the numpy reconstructors of integer scalars: data, not code.
    """
    import numpy as np
    import torch

    if not hasattr(torch.serialization, "add_safe_globals"):  # torch < 2.4, whose torch.load reads them anyway
        return
    integer_dtypes = [type(np.dtype(t)) for t in (np.int8, np.int16, np.int32, np.int64,
                                                    np.uint8, np.uint16, np.uint32, np.uint64)]
    torch.serialization.add_safe_globals([np._core.multiarray.scalar, np.dtype, *integer_dtypes])


def accept_reset_options(module: ModuleType) -> None:
    """Lets ``mbrl.env.cartpole_continuous.CartPoleEnv.reset`` take gymnasium's ``options``.

    MBRL-lib 0.2.0's ``reset(self, seed=None)`` predates the keyword, and gymnasium 1.x's wrappers
    (``TimeLimit``, ``OrderEnforcing``) always pass ``options=None``, so every reset of
    ``cartpole_continuous`` fails there with "unexpected keyword argument 'options'". The env has
    no options to read, so they are accepted and ignored, as gymnasium's own envs ignore the ones
    they do not know. Applying it twice changes nothing.

    Args:
        module (ModuleType): ``mbrl.env.cartpole_continuous``, once imported.
    """
    env_class = module.CartPoleEnv
    reset = env_class.reset
    if "options" in inspect.signature(reset).parameters:
        return

    def reset_with_options(self, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None):
        """MBRL-lib's ``CartPoleEnv.reset(seed)``; ``options`` is accepted for gymnasium >= 1.0."""
        return reset(self, seed=seed)

    reset_with_options.__qualname__ = reset.__qualname__
    env_class.reset = reset_with_options


def state_through_unwrapped(module: ModuleType) -> None:
    """Makes ``mbrl.util.mujoco`` read and set a MuJoCo env's state on ``env.unwrapped``.

    MBRL-lib 0.2.0 reaches ``data`` and ``set_state`` through the wrappers (``env.env.data``,
    ``env.set_state`` on a ``TimeLimit``), which gymnasium 1.x wrappers no longer forward: its
    ``MujocoEnvHandler.get_current_state`` / ``set_env_state`` and ``FreezeMujoco`` (used by
    ``EnvHandler.rollout_env`` and ``mbrl.diagnostics``) raise ``AttributeError`` there, and its
    test for an MBRL-lib MuJoCo env always says no. The same reads on ``env.unwrapped`` work on
    every gymnasium; the step counter stays on the ``TimeLimit``, where MBRL-lib keeps it.

    Args:
        module (ModuleType): ``mbrl.util.mujoco``, once imported.
    """
    def is_mujoco_gym_env(env) -> bool:
        class_module = type(env.unwrapped).__module__
        return "gymnasium.envs.mujoco" in class_module or (
            "mbrl.env." in class_module and hasattr(env.unwrapped, "data"))

    def get_current_state(env) -> Tuple:
        data = env.unwrapped.data
        return (data.qpos.ravel().copy(), data.qvel.ravel().copy()), env._elapsed_steps

    def set_env_state(state: Tuple, env) -> None:
        env.unwrapped.set_state(*state[0])
        env._elapsed_steps = state[1]

    def freeze_enter(self) -> None:
        self._init_state, self._elapsed_steps = get_current_state(self._env)

    def freeze_exit(self, *_args) -> None:
        set_env_state((self._init_state, self._elapsed_steps), self._env)

    module._is_mujoco_gym_env = is_mujoco_gym_env  # looked up by FreezeMujoco and is_correct_env_type
    module.MujocoEnvHandler.get_current_state = staticmethod(get_current_state)
    module.MujocoEnvHandler.set_env_state = staticmethod(set_env_state)
    module.FreezeMujoco.__enter__ = freeze_enter
    module.FreezeMujoco.__exit__ = freeze_exit


class _AfterImport(importlib.abc.MetaPathFinder):
    """Runs a callback on a module right after its first import, without importing it earlier.

    It finds nothing itself: for a watched name it asks the other finders for the module's spec
    and wraps that spec's loader so that the callback follows the module's own code.
    """

    def __init__(self) -> None:
        self.pending: Dict[str, List[Callable[[ModuleType], None]]] = {}

    def find_spec(self, fullname: str, path: Optional[Sequence[str]], target: Optional[ModuleType] = None):
        callbacks = self.pending.pop(fullname, None)
        if callbacks is None:
            return None
        spec = importlib.util.find_spec(fullname)  # the other finders: the name is no longer pending
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        exec_module = spec.loader.exec_module

        def exec_module_then_callbacks(module: ModuleType) -> None:
            exec_module(module)
            for callback in callbacks:
                callback(module)

        spec.loader.exec_module = exec_module_then_callbacks  # this spec's own loader object
        return spec


_after_import = _AfterImport()


def when_imported(name: str, callback: Callable[[ModuleType], None]) -> None:
    """Calls ``callback(module)`` once module ``name`` is imported: now if it already is (in
    ``sys.modules``, also while its own import is still running, in an import cycle), else right
    after its import (whoever imports it). Importing nothing, it keeps the caller light.

    Args:
        name (str): the module's full name, e.g. ``"mbrl.env.cartpole_continuous"``.
        callback (callable): takes the module; it must not raise, since it runs inside that
            module's import.
    """
    if name in sys.modules:
        callback(sys.modules[name])
        return
    _after_import.pending.setdefault(name, []).append(callback)
    if _after_import not in sys.meta_path:
        sys.meta_path.insert(0, _after_import)


def adapt_mbrl() -> None:
    """Applies :func:`accept_reset_options` and :func:`state_through_unwrapped` to MBRL-lib as soon
    as the modules they change are imported (``import mbrl_symbolic`` calls this), under gymnasium
    >= 1.0. gymnasium 0.29 needs neither (its wrappers pass no ``options`` and forward attributes),
    and there the plugin may be imported from inside MBRL-lib's own import (gymnasium's entry point
    runs while ``mbrl.env.cartpole_continuous`` imports gymnasium), before the class exists."""
    try:
        gymnasium = Version(metadata.version("gymnasium"))
    except metadata.PackageNotFoundError:  # nothing to adapt to; check_stack names it
        return
    if gymnasium < Version("1.0"):
        return
    when_imported("mbrl.env.cartpole_continuous", accept_reset_options)
    when_imported("mbrl.util.mujoco", state_through_unwrapped)
