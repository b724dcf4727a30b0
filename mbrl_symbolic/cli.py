"""``mbrl-symbolic`` / ``python -m mbrl_symbolic``: MBRL-lib's examples/main.py as a console script.

Defaults to Symbolic-PETS on toy_1d; any MBRL-lib override works, e.g.
``mbrl-symbolic overrides=pets_cartpole dynamics_model=mlp``.
"""
import hydra
import numpy as np
import omegaconf
import torch

import mbrl.algorithms.mbpo as mbpo
import mbrl.algorithms.pets as pets
import mbrl.util.env

import mbrl_symbolic  # noqa: F401  (checks the stack, registers environments)
from mbrl_symbolic.config import register_resolvers

register_resolvers()


@hydra.main(version_base="1.1", config_path=None, config_name="mbrl_symbolic")
def run(cfg: omegaconf.DictConfig):
    torch.set_num_threads(int(cfg.get("torch_num_threads", 1)))
    env, term_fn, reward_fn = mbrl.util.env.EnvHandler.make_env(cfg)
    np.random.seed(cfg.seed)
    torch.manual_seed(cfg.seed)
    if cfg.algorithm.name == "pets":
        return pets.train(env, term_fn, reward_fn, cfg)
    if cfg.algorithm.name == "mbpo":
        test_env, *_ = mbrl.util.env.EnvHandler.make_env(cfg)
        return mbpo.train(env, test_env, term_fn, cfg)
    raise ValueError(f"algorithm={cfg.algorithm.name!r} is not supported by this CLI; use pets or mbpo.")


def main() -> None:
    run()


if __name__ == "__main__":
    main()
