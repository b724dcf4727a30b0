"""``mbrl-symbolic`` / ``python -m mbrl_symbolic``: MBRL-lib's examples/main.py as a console script.

Defaults to Symbolic-PETS on toy_1d; any MBRL-lib override works, e.g.
``mbrl-symbolic overrides=pets_cartpole dynamics_model=mlp``. A configuration error (one Hydra finds
while composing, against the structured configs of :mod:`mbrl_symbolic.settings`, or one found
after) ends the run with exit status 2 and one message naming the key, before any environment
step; any other error is a bug and keeps its traceback.
"""
from mbrl_symbolic._compat import allow_mbrl_checkpoints, check_stack

check_stack()  # before hydra and mbrl are imported: a broken stack gets one message naming the fix
allow_mbrl_checkpoints()  # MLP runs reload MBRL-lib's own model files too

import os  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402

import hydra  # noqa: E402
import numpy as np  # noqa: E402
import omegaconf  # noqa: E402
import torch  # noqa: E402
from hydra.errors import (ConfigCompositionException, Hydra14MigrationWarning,  # noqa: E402
                          InstantiationException, MissingConfigException)

import mbrl.algorithms.mbpo as mbpo  # noqa: E402
import mbrl.algorithms.pets as pets  # noqa: E402

from mbrl_symbolic.checks import ConfigError  # noqa: E402
from mbrl_symbolic.config import register_resolvers, validate  # noqa: E402
from mbrl_symbolic.envs import make_env  # noqa: E402

# MBRL-lib's yaml files need Hydra 1.1 semantics (`# @package _group_`); the warnings about that
# concern MBRL-lib's files, not the user's run.
warnings.filterwarnings("ignore", category=Hydra14MigrationWarning)
warnings.filterwarnings("ignore", message=".*deprecated keyword in package header", category=UserWarning)
register_resolvers()

EXIT_CONFIG_ERROR = 2
# A TypeError raised by the call itself, not inside the target: a key the target does not take.
_SIGNATURE_ERROR = re.compile(r"unexpected keyword argument|missing \d+ required (positional|keyword)")


def config_error_message(error: BaseException) -> str:
    """The message of a configuration error, or '' when ``error`` is a bug.

    Configuration errors are the plugin's :class:`ConfigError` (raised anywhere, e.g. in a
    constructor that Hydra calls), OmegaConf's errors (missing or mistyped keys), and Hydra
    instantiation errors that name a target it cannot import or a key the target does not take.
    """
    chain = []
    while error is not None:
        chain.append(error)
        error = error.__cause__
    for e in chain:
        if isinstance(e, ConfigError):
            return str(e)
    if isinstance(chain[0], (ConfigCompositionException, MissingConfigException)):
        return "\n".join(str(e) for e in chain)
    if isinstance(chain[0], omegaconf.errors.OmegaConfBaseException):
        return str(chain[0])
    if isinstance(chain[0], InstantiationException) and (
        len(chain) == 1 or isinstance(chain[-1], ImportError)
        or (isinstance(chain[-1], TypeError) and _SIGNATURE_ERROR.search(str(chain[-1])))
    ):
        # Hydra's own hint to set HYDRA_FULL_ERROR: the cause it would show follows here.
        return "\n".join(str(e).replace(", set env var HYDRA_FULL_ERROR=1 to see chained exception", "")
                         for e in chain)
    return ""


@hydra.main(version_base="1.1", config_path=None, config_name="mbrl_symbolic")
def run(cfg: omegaconf.DictConfig):
    env, term_fn, reward_fn = make_env(cfg)
    validate(cfg, env)
    if cfg.algorithm.name not in ("pets", "mbpo"):
        raise ConfigError(f"algorithm={cfg.algorithm.name!r}: this CLI runs pets or mbpo")
    torch.set_num_threads(cfg.get("torch_num_threads", 1))
    np.random.seed(cfg.seed)
    torch.manual_seed(cfg.seed)
    if cfg.algorithm.name == "pets":
        return pets.train(env, term_fn, reward_fn, cfg)
    test_env, *_ = make_env(cfg)
    return mbpo.train(env, test_env, term_fn, cfg)


def main() -> None:
    # Errors come back here, whether Hydra met them composing the config or the run raised them:
    # a configuration error ends with one message and exit status 2, a bug with its traceback.
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        run()
    except Exception as error:
        message = config_error_message(error)
        if not message:
            raise
        print(message, file=sys.stderr)
        sys.exit(EXIT_CONFIG_ERROR)


if __name__ == "__main__":
    main()
