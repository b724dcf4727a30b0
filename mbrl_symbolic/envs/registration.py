"""The gymnasium ids of the plugin's environments, and their registration.

Two ways in, one registration: gymnasium 0.29 calls :func:`register_envs` on ``import gymnasium``
(the ``gymnasium.envs`` entry point ``mbrl_symbolic`` in pyproject.toml, whose name is the
namespace); gymnasium 1.x no longer loads such entry points, so ``import mbrl_symbolic`` (any part
of the plugin: its env factory, models, CLI, or Hydra's search-path plugin) calls
:func:`register_on_gymnasium_import`. The entry point runs while gymnasium itself is half
imported, and an exception from importing this module would break every ``import gymnasium`` in
the environment, so this module imports only the standard library and the plugin's import hook,
and the environment classes are named by string.
"""
from mbrl_symbolic._compat import when_imported

TOY_1D_ID = "mbrl_symbolic/Toy1D-v0"
# gymnasium's Swimmer-v4 (same spec) with its model migrated to MuJoCo 3 (envs/mujoco_v4.py).
SWIMMER_V4_ID = "mbrl_symbolic/Swimmer-v4"


def register_envs() -> None:
    """Registers :data:`TOY_1D_ID` (the paper's toy MDP, 10-step episodes) and
    :data:`SWIMMER_V4_ID` (1000-step episodes, as gymnasium's Swimmer-v4) with gymnasium; ids
    already registered are left as they are.

    Full ids are given, so a direct call outside gymnasium's ``namespace("mbrl_symbolic")``
    context registers the same ids.
    """
    from gymnasium.envs.registration import register, registry

    if TOY_1D_ID not in registry:
        register(id=TOY_1D_ID, entry_point="mbrl_symbolic.envs.toy_1d:Toy1DEnv", max_episode_steps=10)
    if SWIMMER_V4_ID not in registry:
        register(id=SWIMMER_V4_ID, entry_point="mbrl_symbolic.envs.mujoco_v4:SwimmerV4", max_episode_steps=1000,
                 reward_threshold=360.0)


def register_on_gymnasium_import() -> None:
    """Calls :func:`register_envs` once gymnasium is imported (now, if it already is), without
    importing gymnasium itself."""
    when_imported("gymnasium", lambda _gymnasium: register_envs())
