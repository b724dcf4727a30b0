"""Hydra search-path plugin of mbrl-symbolic.

Every Hydra app then sees the plugin's config groups ahead of its own (``dynamics_model=symbolic``,
``overrides=pets_toy_1d``, ``action_optimizer=cem|icem|mppi`` and MBRL-lib's stock groups repaired
for Hydra 1.3), followed by the groups shipped in the mbrl wheel (``overrides=pets_cartpole``...).
Importing it stores the symbolic model's structured config in Hydra's ConfigStore, the schema
``dynamics_model=symbolic`` composes onto (:mod:`mbrl_symbolic.settings`).
"""
import importlib.util
import pathlib

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin

from mbrl_symbolic.settings import register_configs

# Hydra imports every search-path plugin before it composes a config: the schema is there in time.
register_configs()


def _config_dir(package: str, *parts: str):
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        return None
    path = pathlib.Path(next(iter(spec.submodule_search_locations)), *parts)
    return path if path.is_dir() else None


class MbrlSymbolicSearchPathPlugin(SearchPathPlugin):
    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        plugin_conf = _config_dir("mbrl_symbolic", "conf")
        if plugin_conf is not None:
            search_path.prepend(provider="mbrl-symbolic", path=f"file://{plugin_conf}")
        mbrl_conf = _config_dir("mbrl", "examples", "conf")
        if mbrl_conf is not None:
            search_path.append(provider="mbrl", path=f"file://{mbrl_conf}")
