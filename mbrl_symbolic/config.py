"""OmegaConf resolvers of the plugin's configs, and up-front checks of a composed run config: value
ranges, release 0.1's names (refused, naming the key that replaced each) and the `symbolic_search` keys."""
from typing import Any, Dict, List, Mapping, Optional, Tuple

import gymnasium as gym
import omegaconf
import torch
from omegaconf import OmegaConf

from mbrl_symbolic.checks import ConfigError, check_number


# Release 0.1's names (overrides.<old>), which version 1.0 refuses with the key to use instead.
# Any other overrides.symbolic_<key> was a regressor key: dynamics_model.regressor.<key>.
RENAMED = {
    "symbolic_fit_time_limit": "budget.fit_time_limit",
    "symbolic_search_rows": "budget.search_rows",
    "symbolic_model_selection": "selection.rule",
    "symbolic_reuse_tolerance": "reuse.tolerance",
    "symbolic_fit_backend": "backend.name",
    "symbolic_noise_model": "noise.model",
    "known_equations": "priors.known_equations",
    "known_equations_mode": "priors.known_mode",
    "seed_equations": "priors.seed_equations",
    "obs_names": "variables.obs_names",
    "act_names": "variables.act_names",
}
# Keys that version 1.0 removed, with where their setting went.
REMOVED = {
    "symbolic_pole_margin": "the check that a law is defined around the data is part of the fit (mbrl_symbolic.fitting.domain)",
    "symbolic_ray_address": "Ray joins the cluster of the RAY_ADDRESS environment variable",
    "symbolic_n_jobs": "the processes and Ray backends run one fit per core",
    "symbolic_multistep_horizon": "multi-step constants were removed in 1.0 (docs/notes/results_log.md section 9)",
    "symbolic_multistep_iterations": "multi-step constants were removed in 1.0 (docs/notes/results_log.md section 9)",
}


# The top-level keys that conf/symbolic_regressor/operon.yaml reads (a sweep's tiny searches).
SYMBOLIC_SEARCH_KEYS = ("row_evaluations", "population_size")


def refuse_release_01_keys(overrides: Optional[Mapping[str, Any]]) -> None:
    """Raises a :class:`ConfigError` naming each release-0.1 key set in the run's ``overrides``
    node and the key that replaces it."""
    problems = []
    for old in list(overrides or ()):
        new = RENAMED.get(old) or (f"regressor.{old[len('symbolic_'):]}"
                                   if old.startswith("symbolic_") and old not in REMOVED else None)
        if new is not None:
            problems.append(f"overrides.{old} was removed in mbrl-symbolic 1.0: set dynamics_model.{new} (per "
                            f"environment: conf/symbolic_overrides/"
                            f"{'<regressor>/' if new.startswith('regressor.') else ''}<overrides>.yaml)")
        elif old in REMOVED:
            problems.append(f"overrides.{old} was removed in mbrl-symbolic 1.0: {REMOVED[old]}")
    if problems:
        raise ConfigError("; ".join(problems) + ".")


def default_device() -> str:
    return "cuda:0" if torch.cuda.is_available() else "cpu"


def register_resolvers() -> None:
    """``${mbrl_symbolic_default_device:}``: CUDA when available, else the CPU."""
    if not OmegaConf.has_resolver("mbrl_symbolic_default_device"):
        OmegaConf.register_new_resolver("mbrl_symbolic_default_device", default_device)


# (key, the check's bounds); keys absent from a config (e.g. CEM keys under MPPI) are skipped.
_NUMBER_KEYS: List[Tuple[str, Dict[str, Any]]] = [
    *((key, {"low": low, "integer": True}) for key, low in (
        ("seed", 0), ("torch_num_threads", 1), ("overrides.num_steps", 1), ("overrides.trial_length", 1),
        ("overrides.freq_train_model", 1), ("overrides.model_batch_size", 1), ("overrides.planning_horizon", 1),
        ("overrides.cem_num_iters", 1), ("overrides.cem_population_size", 1), ("overrides.num_elites", 1),
        ("overrides.patience", 1), ("overrides.num_epochs_train_model", 1),
        ("algorithm.initial_exploration_steps", 0), ("algorithm.num_particles", 1), ("algorithm.dataset_size", 1),
        ("dynamics_model.ensemble_size", 1))),
    ("overrides.cem_elite_ratio", {"low": 0, "high": 1, "strict": True}),
    ("overrides.cem_alpha", {"low": 0, "high": 1}),
    ("overrides.validation_ratio", {"low": 0, "high": 1, "strict_high": True}),
]


def validate(cfg: omegaconf.DictConfig, env: gym.Env) -> None:
    """Checks a composed config against itself and the environment before any expensive work.

    Raises:
        ConfigError: listing every problem found, each with its key and the valid values.
    """
    problems: List[str] = []
    target = str(OmegaConf.select(cfg, "dynamics_model._target_", default=""))
    if target.startswith("mbrl_symbolic."):
        try:
            refuse_release_01_keys(OmegaConf.select(cfg, "overrides", default=None))
        except ConfigError as e:
            problems.append(str(e))
        search = OmegaConf.select(cfg, "symbolic_search", default=None)
        unknown = sorted(set(search or ()) - set(SYMBOLIC_SEARCH_KEYS))
        if unknown:
            problems.append(f"symbolic_search.{unknown[0]}: the symbolic searches read only "
                            f"{', '.join('symbolic_search.' + k for k in SYMBOLIC_SEARCH_KEYS)}")
        if OmegaConf.select(cfg, "algorithm.normalize", default=False):
            problems.append("algorithm.normalize=true: SymbolicEnsemble standardises its inputs itself and writes its "
                            "equations in the environment's raw variables; set algorithm.normalize=false.")
    for key, bounds in _NUMBER_KEYS:
        value = OmegaConf.select(cfg, key, default=None)
        try:
            if value is not None:
                check_number(key, value, **bounds)
        except ConfigError as e:
            problems.append(str(e))
    lr = OmegaConf.select(cfg, "overrides.model_lr", default=None)
    # MBRL-lib trains its own models with Adam at this rate; the symbolic model does not use it.
    if lr is not None and not target.startswith("mbrl_symbolic.") and not (
            isinstance(lr, (int, float)) and not isinstance(lr, bool) and 0 < lr < 1):
        problems.append(f"overrides.model_lr={lr!r}: {target or 'the model'} trains with this learning rate, which "
                        "must be a number in (0, 1). MBRL-lib 0.2.0's pets_inv_pendulum.yaml writes `00143`, which "
                        "YAML reads as the octal integer 99, and the network diverges: pass overrides.model_lr=0.00143")
    members = OmegaConf.select(cfg, "dynamics_model.ensemble_size", default=None)
    elites = OmegaConf.select(cfg, "overrides.num_elites", default=None)
    if isinstance(members, int) and isinstance(elites, int) and elites > members:
        problems.append(f"overrides.num_elites={elites}: more elites than dynamics_model.ensemble_size={members}")
    if not isinstance(env.observation_space, gym.spaces.Box) or len(env.observation_space.shape) != 1:
        problems.append(f"the environment's observation space {env.observation_space} is not a 1-D Box")
    elif not isinstance(env.action_space, gym.spaces.Box) or len(env.action_space.shape) != 1:
        problems.append(f"the environment's action space {env.action_space} is not a 1-D Box")
    else:
        obs, act = env.observation_space.shape[0], env.action_space.shape[0]
        learned = bool(OmegaConf.select(cfg, "algorithm.learned_rewards", default=False))
        for key, want in (("in_size", obs + act), ("out_size", obs + int(learned))):
            value = OmegaConf.select(cfg, f"dynamics_model.{key}", default=None, throw_on_missing=False)
            if value is not None and value != want:
                problems.append(f"dynamics_model.{key}={value}: this environment needs {want} "
                                f"(or leave it unset and MBRL-lib fills it in)")
    if problems:
        raise ConfigError("invalid configuration:\n  - " + "\n  - ".join(problems))
