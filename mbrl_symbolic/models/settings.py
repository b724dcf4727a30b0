"""From the constructor's groups to what a training round needs: each group typed and checked
(:mod:`mbrl_symbolic.settings`), release 0.1's ``overrides.symbolic_*`` names mapped onto them, and
the :class:`~mbrl_symbolic.fitting.FitSettings` of a round."""
import logging
import warnings
from typing import Any, Dict, List, Mapping, Optional, Tuple

import omegaconf
from omegaconf import OmegaConf

from mbrl_symbolic import settings as groups
from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.fitting import FitSettings
from mbrl_symbolic.regressors import RegressorCfg, check_regressor
from mbrl_symbolic.variables import Variables, target_expressions

log = logging.getLogger(__name__)

# A group as a dataclass of mbrl_symbolic.settings, a mapping, a DictConfig (Hydra's node) or None.
GroupValue = Any

# Release 0.1's per-environment aliases (overrides.<old>) -> their key in dynamics_model. Any other
# overrides.symbolic_<key> was a regressor key: dynamics_model.regressor.<key>. Removed in 0.3.
DEPRECATED = {
    "symbolic_fit_time_limit": "budget.fit_time_limit",
    "symbolic_search_rows": "budget.search_rows",
    "symbolic_model_selection": "selection.rule",
    "symbolic_pole_margin": "selection.pole_margin",
    "symbolic_reuse_tolerance": "reuse.tolerance",
    "symbolic_fit_backend": "backend.name",
    "symbolic_n_jobs": "backend.n_jobs",
    "symbolic_ray_address": "backend.ray_address",
    "symbolic_multistep_horizon": "multistep.horizon",
    "symbolic_multistep_iterations": "multistep.iterations",
    "symbolic_noise_model": "noise.model",
    "known_equations": "priors.known_equations",
    "known_equations_mode": "priors.known_mode",
    "seed_equations": "priors.seed_equations",
    "obs_names": "variables.obs_names",
    "act_names": "variables.act_names",
}


def deprecated_keys(overrides: GroupValue) -> Dict[str, Any]:
    """``{new key: value}`` for each release-0.1 alias set in ``overrides``, each with a warning."""
    if overrides is None:
        return {}
    found = {}
    for old in list(overrides.keys()):
        new = DEPRECATED.get(old) or (f"regressor.{old[len('symbolic_'):]}" if old.startswith("symbolic_") else None)
        if new is None:
            continue  # only these keys are resolved: the rest of `overrides` is MBRL-lib's
        if isinstance(overrides, omegaconf.DictConfig) and OmegaConf.is_missing(overrides, old):
            continue
        value = overrides[old]
        if isinstance(value, omegaconf.Container):
            value = OmegaConf.to_container(value, resolve=True)
        where = "<regressor>/<overrides>" if new.startswith("regressor.") else "<overrides>"
        message = (f"overrides.{old} is deprecated and will be removed in mbrl-symbolic 0.3: set "
                   f"dynamics_model.{new} (per environment: conf/symbolic_overrides/{where}.yaml).")
        warnings.warn(message, DeprecationWarning, stacklevel=3)
        log.warning("%s", message)
        found[new] = value
    return found


def build_groups(values: Mapping[str, GroupValue], deprecated: Mapping[str, Any]) -> groups.Groups:
    """Each group from a dataclass instance, a mapping or a DictConfig (Hydra's node), or None for
    its defaults; a deprecated alias applies where the key still has its default."""
    built = {}
    for name, cls in groups.GROUPS.items():
        value = values.get(name)
        try:
            node = OmegaConf.merge(OmegaConf.structured(cls), {} if value is None else value)
            default = OmegaConf.structured(cls)
            for key, alias in deprecated.items():
                group, field = key.split(".", 1)
                if group != name:
                    continue
                if node[field] != default[field]:  # the new key was set: it wins, as on the command line
                    log.warning("dynamics_model.%s=%s is set: the deprecated alias (%r) is ignored", key,
                                getattr(node[field], "value", node[field]), alias)
                    continue
                try:
                    node = OmegaConf.merge(node, {field: alias})
                except omegaconf.errors.OmegaConfBaseException as e:
                    old = next(o for o, n in DEPRECATED.items() if n == key)
                    raise ConfigError(f"overrides.{old} (deprecated, now dynamics_model.{key}): "
                                      f"{str(getattr(e, 'msg', None) or e).splitlines()[0]}") from None
            built[name] = OmegaConf.to_object(node)
        except ConfigError:
            raise
        except (omegaconf.errors.OmegaConfBaseException, ValueError) as e:
            key = ".".join(filter(None, ["dynamics_model", name, getattr(e, "full_key", None)]))
            raise ConfigError(f"{key}: {str(getattr(e, 'msg', None) or e).splitlines()[0]}") from None
    return groups.Groups(**built)


def checked_regressor(regressor: RegressorCfg, deprecated: Mapping[str, Any], fit_time_limit: Optional[float]
                      ) -> Tuple[omegaconf.DictConfig, Optional[float]]:
    """The regressor node (deprecated aliases applied), checked by building it once, and the round
    time limit that applies to it (None for a regressor without a ``max_time`` parameter)."""
    # As in release 0.1, an alias reaches only a regressor whose node has that key (Operon's, not SINDy's).
    renamed = {key.split(".", 1)[1]: v for key, v in deprecated.items()
               if key.startswith("regressor.") and key.split(".", 1)[1] in regressor}
    cfg, time_boundable = check_regressor({**regressor, **renamed} if renamed else regressor)
    if fit_time_limit is not None and not time_boundable:
        # Such regressors (e.g. the SINDy adapter) are bounded by their own iteration limits.
        log.warning("dynamics_model.budget.fit_time_limit=%g is not applied: %s has no max_time parameter",
                    fit_time_limit, cfg._target_)
        fit_time_limit = None
    return cfg, fit_time_limit


def fit_settings(regressor: omegaconf.DictConfig, variables: Variables, in_size: int, g: groups.Groups,
                 members: int, outputs: int) -> FitSettings:
    """The :class:`~mbrl_symbolic.fitting.FitSettings` of a :class:`SymbolicEnsemble`'s groups for
    ``members`` members of ``outputs`` outputs; raises :class:`~mbrl_symbolic.checks.ConfigError`
    naming a key that cannot work."""
    if g.multistep.horizon > 1 and variables.inputs[:len(variables.observations)] != variables.observations:
        raise ConfigError("dynamics_model.multistep.horizon > 1 rolls the observation forward, but with an "
                          "obs_process_fn the model's inputs are processed features: use multistep.horizon=1.")
    known: List[List[Expression]] = target_expressions(
        "priors.known_equations", {k: [v] for k, v in (g.priors.known_equations or {}).items()}, variables, in_size)
    seeds = target_expressions("priors.seed_equations", g.priors.seed_equations or {}, variables, in_size)
    symbol_sets = operator_sets(regressor, g)
    noise = None if g.noise.model is None else g.noise.model.value
    observed = variables.inputs[:len(variables.observations)] == variables.observations
    return FitSettings(
        regressor, g.selection.rule.value, g.selection.holdout.value, g.selection.shell_fraction,
        len(variables.observations) if observed else None, g.selection.pool,
        shared_searches(g, members, outputs, len(symbol_sets)), symbol_sets, g.selection.pole_margin,
        g.budget.search_rows,
        g.reuse.tolerance, g.reuse.min_r2,
        known=tuple(k[0] if k else None for k in known), refit_known=g.priors.known_mode == groups.KnownMode.refit,
        seeds=tuple(map(tuple, seeds)), multistep_horizon=g.multistep.horizon,
        multistep_iterations=g.multistep.iterations, delta=tuple(variables.delta),
        reward_over_next_state=g.variables.reward_over_next_state and variables.learned_rewards and observed,
        refit_candidates=g.selection.refit_candidates,
        noise_model=noise,
        noise_regressor=None if noise is None else _smaller(regressor))


def shared_searches(g: groups.Groups, members: int, outputs: int, symbol_sets: int) -> Optional[int]:
    """The searches per output that ``budget.max_searches`` gives each round, or None where the
    members search their own rows (the cap does not bind, or the selection cannot share); at least
    one per operator set (``symbol_sets`` of :func:`operator_sets`), so that
    ``selection.alternative_symbols`` is searched wherever it is set."""
    cap = g.budget.max_searches
    if cap is None or members * outputs <= cap:
        return None
    if g.selection.holdout != groups.Holdout.shell or not g.selection.pool:
        log.warning("dynamics_model.budget.max_searches=%d is not applied: %d members x %d outputs search their own "
                    "rows, because shared searches choose on the held-out shell among pooled candidates "
                    "(selection.holdout=shell, selection.pool=true); set budget.max_searches=null to silence this",
                    cap, members, outputs)
        return None
    per_output = max(1, cap // outputs)
    if per_output < symbol_sets:
        # With one search per output the alternation would search the regressor's symbols only, and the
        # user's alternative_symbols would be dropped without a word.
        log.warning("dynamics_model.budget.max_searches=%d gives %d search(es) per output, fewer than the %d "
                    "operator sets of selection.alternative_symbols=%s: searching %d per output (%d a round); "
                    "set selection.alternative_symbols=null to keep to the cap", cap, per_output, symbol_sets,
                    g.selection.alternative_symbols, symbol_sets, symbol_sets * outputs)
        per_output = symbol_sets
    log.info("budget.max_searches=%d: shared searches per output: %d (instead of one per member: %d members x %d "
             "outputs)", cap, per_output, members, outputs)
    return per_output


def operator_sets(regressor: omegaconf.DictConfig, g: groups.Groups) -> Tuple[Optional[str], ...]:
    """The ``allowed_symbols`` the searches of an output take in turn: the regressor's own, then
    with ``selection.alternative_symbols`` added; empty where there is nothing to alternate."""
    extra = [s.strip() for s in (g.selection.alternative_symbols or "").split(",") if s.strip()]
    if not extra:
        return ()
    if "allowed_symbols" not in regressor:
        log.warning("dynamics_model.selection.alternative_symbols=%s is not applied: %s has no allowed_symbols; "
                    "set selection.alternative_symbols=null to silence this", ",".join(extra), regressor._target_)
        return ()
    base = [s.strip() for s in str(regressor.allowed_symbols).split(",") if s.strip()]
    added = [s for s in extra if s not in base]
    if not added:
        return ()
    extended = ",".join(base + added)
    try:
        check_regressor({**regressor, "allowed_symbols": extended})
    except ConfigError as e:
        raise ConfigError(f"dynamics_model.selection.alternative_symbols={g.selection.alternative_symbols}: "
                          f"{str(e).split(': ', 1)[-1]}") from None
    return None, extended


def _smaller(regressor: omegaconf.DictConfig) -> omegaconf.DictConfig:
    """The regressor for noise models: log squared residuals never fit well, so a poor fit must not
    extend the search (``retry_factor`` 1) and the budget is capped at 5e4 evaluations."""
    cfg = regressor.copy()
    if "retry_factor" in cfg:
        cfg.retry_factor = 1
    if "max_evaluations" in cfg:
        cfg.max_evaluations = min(int(cfg.max_evaluations), 50_000)
    return cfg
