"""``mbrl-symbolic`` / ``python -m mbrl_symbolic``: MBRL-lib's examples/main.py as a console script.

Defaults to Symbolic-PETS on toy_1d; any MBRL-lib override works, e.g.
``mbrl-symbolic overrides=pets_cartpole dynamics_model=mlp``. A configuration error ends the run
with exit status 2 and one message naming the key, before any environment step.
"""
import logging
import sys
import warnings

import hydra
import numpy as np
import omegaconf
import torch
from hydra.errors import Hydra14MigrationWarning, InstantiationException

import mbrl.algorithms.mbpo as mbpo
import mbrl.algorithms.pets as pets

import mbrl_symbolic  # noqa: F401  (checks the stack, registers environments)
from mbrl_symbolic.config import ConfigError, register_resolvers, validate
from mbrl_symbolic.envs import make_env

log = logging.getLogger(__name__)
# MBRL-lib's yaml files need Hydra 1.1 semantics (`# @package _group_`); the warnings about that
# concern MBRL-lib's files, not the user's run.
warnings.filterwarnings("ignore", category=Hydra14MigrationWarning)
warnings.filterwarnings("ignore", message=".*deprecated keyword in package header", category=UserWarning)
register_resolvers()

EXIT_CONFIG_ERROR = 2


def _user_error(error: BaseException) -> str:
    """The message of a configuration problem (its innermost cause), or '' for a genuine crash."""
    if not isinstance(error, (ConfigError, InstantiationException, omegaconf.errors.OmegaConfBaseException)):
        return ""
    message = str(error)
    while error is not None:  # the deepest ValueError is the plugin's own check, if any
        if isinstance(error, ValueError):
            message = str(error)
        error = error.__cause__
    return message


@hydra.main(version_base="1.1", config_path=None, config_name="mbrl_symbolic")
def run(cfg: omegaconf.DictConfig):
    try:
        torch.set_num_threads(int(cfg.get("torch_num_threads", 1)))
        env, term_fn, reward_fn = make_env(cfg)
        validate(cfg, env)
        if cfg.algorithm.name not in ("pets", "mbpo"):
            raise ConfigError(f"algorithm={cfg.algorithm.name!r}: this CLI runs pets or mbpo")
        np.random.seed(cfg.seed)
        torch.manual_seed(cfg.seed)
        if cfg.algorithm.name == "pets":
            return pets.train(env, term_fn, reward_fn, cfg)
        test_env, *_ = make_env(cfg)
        return mbpo.train(env, test_env, term_fn, cfg)
    except Exception as error:
        message = _user_error(error)
        if not message:
            raise
        log.error("%s", message)
        sys.exit(EXIT_CONFIG_ERROR)


def main() -> None:
    run()


if __name__ == "__main__":
    main()
