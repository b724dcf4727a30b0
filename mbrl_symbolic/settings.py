"""The symbolic model's settings: one typed dataclass per group a user thinks in, each knob defined
and documented once, here. The model, the fitting code (:class:`~mbrl_symbolic.fitting.FitSettings`
holds these groups themselves) and the checks all read them from here.

The groups are Hydra structured configs (:func:`register_configs`): ``dynamics_model=symbolic``
composes onto :class:`SymbolicEnsembleConfig`, so Hydra rejects an unknown key, a value of the
wrong type or an unknown choice while it composes the run config, before anything is built.
Value ranges are checked when a group is built (``__post_init__``), with a
:class:`~mbrl_symbolic.checks.ConfigError` that names the key. The user guide's configuration table is
generated from the ``doc`` metadata of these fields (``tests/test_settings.py`` checks it).

Per-environment values live in ``conf/symbolic_overrides/<overrides>.yaml`` (package
``dynamics_model``), which every symbolic ``dynamics_model`` option loads when it exists for the
chosen ``overrides=<overrides>``; command-line values still win.
"""
import enum
import os
from dataclasses import dataclass, field, fields
from typing import Any, Dict, List, Mapping, Optional

import omegaconf
from omegaconf import MISSING, OmegaConf

from mbrl_symbolic.checks import ConfigError, check_number

DYNAMICS_MODEL = "dynamics_model"


def _doc(text: str, default: Any = None, **kwargs: Any) -> Any:
    if "default_factory" in kwargs:
        return field(metadata={"doc": text}, **kwargs)
    return field(default=default, metadata={"doc": text})


def _check(key: str, value: Any, low: float = 0.0, integer: bool = False, strict: bool = False,
           optional: bool = True) -> None:
    check_number(f"{DYNAMICS_MODEL}.{key}", value, low=low, integer=integer, strict=strict, optional=optional)


def cpu_count() -> int:
    """The cores this process may run on (its affinity mask where the OS has one)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


class SelectionRule(str, enum.Enum):
    """How one expression is chosen from a search's candidates (see
    :func:`mbrl_symbolic.front.select_from_front`)."""

    one_se = "one_se"
    paired_se = "paired_se"
    best = "best"
    bic = "bic"
    mdl = "mdl"


class Holdout(str, enum.Enum):
    """Which held-out rows choose each member's expression (see
    :func:`mbrl_symbolic.fitting.rows.shell_split`)."""

    out_of_bag = "out_of_bag"
    shell = "shell"


class FitBackendName(str, enum.Enum):
    serial = "serial"
    processes = "processes"
    ray = "ray"


class KnownMode(str, enum.Enum):
    fixed = "fixed"
    refit = "refit"


class NoiseModel(str, enum.Enum):
    constant = "constant"
    heteroscedastic = "heteroscedastic"
    auto = "auto"


@dataclass
class BudgetConfig:
    """How much searching one training round does. One search's own budget is the regressor's
    (Operon's ``regressor.row_evaluations``: a count of evaluations, the same on every machine)."""

    search_rows: Optional[int] = _doc(
        "Each search sees at most this many of a member's rows; the chosen law's constants are then fitted "
        "on all of them, so a round's cost stops growing with the data. Lower it when rounds on a large buffer "
        "are too slow; null: all rows.", 1000)
    max_searches: Optional[int] = _doc(
        "The most searches one round runs. Where one per member and output would be more, each output gets "
        "max(1, max_searches // outputs) searches on all members' rows together (less the held-out shell), "
        "every member choosing among their candidates and refitting the law's constants on its own rows "
        "(needs selection.holdout=shell). Raise it on a machine with more cores for members that differ more; "
        "null: one search per member and output.", 18)
    fit_time_limit: Optional[float] = _doc(
        "A safety net, in wall-clock seconds, for one training round's searches, set far above a normal round so "
        "that the equations depend on the seed and the data only (the residual networks train after it, in "
        "seconds). When it fires, the searches it stopped depend on this machine's speed, and the round says so "
        "with a warning and in equations.md. Lower it only to bound a round's time on a slow machine; null: none.",
        3600.0)

    def __post_init__(self):
        _check("budget.search_rows", self.search_rows, low=2, integer=True)
        _check("budget.max_searches", self.max_searches, low=1, integer=True)
        _check("budget.fit_time_limit", self.fit_time_limit, strict=True)


@dataclass
class SelectionConfig:
    """How each member's expression is chosen from the search's candidates, on held-out rows."""

    rule: SelectionRule = _doc(
        "paired_se: the smallest candidate whose row-by-row excess loss over the lowest is within its own "
        "standard error (rows that every candidate misses alike, such as a joint limit, cancel; the loss is "
        "Huber's, so a few rows that no candidate describes, such as a clip, weigh as their distance); one_se: the "
        "smallest within one standard error of the lowest held-out error; best: the lowest held-out error; "
        "bic, mdl: the lowest criterion. Change it to trade a law's size against its accuracy.",
        SelectionRule.paired_se)
    holdout: Holdout = _doc(
        "shell: the rows whose observations lie farthest from the data's centre are held out of the search, "
        "which stops and chooses on them, so the chosen law must hold beyond the rows it was fitted on; its "
        "constants are then refitted on all the member's rows. out_of_bag: the rows other members drew. "
        "Change it for data with no outer region that matters (e.g. a fixed grid).", Holdout.shell)
    alternative_symbols: Optional[str] = _doc(
        "Operators (Operon symbols, comma-separated) that every other search of an output adds to "
        "regressor.allowed_symbols; the held-out choice keeps a law with them only where it is the smallest "
        "within the rule's reach, and only where it is defined around the data (no pole, no log of a "
        "non-positive value, no exp past 50). The default can write rational, exponential and logarithmic laws "
        "(saturating rates, sigmoids, Arrhenius and Gompertz laws) exactly; add fmin,fmax when a round's log "
        "names outputs whose laws leave rows they do not describe (joint limits, clips, contacts). null: every "
        "search uses allowed_symbols.", "div,exp,log")


@dataclass
class ReuseConfig:
    """Keeping the previous round's laws where they still hold."""

    tolerance: Optional[float] = _doc(
        "Before searching, keep last round's law (constants refitted on the member's new rows) when its "
        "held-out error is at most (1 + tolerance) x what it was in the round it was searched. Lower it for "
        "models that must follow changing data closely; null: search every output every round.", 1.0)

    def __post_init__(self):
        _check("reuse.tolerance", self.tolerance)


@dataclass
class BackendConfig:
    """Where a round's fits run; every backend gives the same equations for the same seed, and
    each uses the machine's cores as it finds them."""

    name: FitBackendName = _doc(
        "serial (one fit after another, each on every core), processes (one worker process per core, one "
        "thread each) or ray (Ray tasks of one CPU each, on the cluster of the RAY_ADDRESS environment "
        "variable, else on a local instance). Change it on machines with many cores, or to fit on a cluster.",
        FitBackendName.serial)

    def threads_per_fit(self) -> int:
        """Each fit's threads: every core for serial fits, one where fits run side by side."""
        return cpu_count() if self.name == FitBackendName.serial else 1


@dataclass
class PriorsConfig:
    """What the user knows about the dynamics, as equations over the variable names."""

    # Any, not Dict: OmegaConf 2.3 cannot merge a command-line mapping into a typed dict node in struct mode.
    known_equations: Optional[Any] = _doc(
        "Output name (as equations print it, without the prime; `reward`) -> its next-value equation, e.g. "
        "{x: 'x + 0.02*x_dot'}. Such outputs are not searched. Set it for the parts of the physics you know.")
    known_mode: KnownMode = _doc(
        "fixed: known equations as written; refit: as structures whose constants are fitted on each "
        "member's rows (when you know the form but not the constants).", KnownMode.fixed)
    seed_equations: Optional[Any] = _doc(
        "Output name -> equations that join the search's candidates (constants refitted) before selection: "
        "a guess the held-out rows may confirm. Set it for a law you suspect but do not know.")


@dataclass
class NoiseConfig:
    """A probabilistic ensemble, as PETS' Gaussian members (dynamics_model=symbolic_gaussian)."""

    model: Optional[NoiseModel] = _doc(
        "Each output also gets a log-variance fitted on what its mean (the law and its residual) leaves on the "
        "member's out-of-bag rows: constant, heteroscedastic (a searched function of the inputs, kept within the range of its values "
        "on those rows) or auto (heteroscedastic where it predicts held-out residuals better). The planner then "
        "samples from it, and scores and elites use the Gaussian NLL. Set it for noisy systems; null: a "
        "deterministic ensemble.")


@dataclass
class VariablesConfig:
    """What the inputs and outputs are: the names in equations, and MBRL-lib's wrapper settings."""

    obs_names: Optional[List[str]] = _doc(
        "Observation names in equations; by default the environment's documented names where known "
        "(mbrl_symbolic.variables.KNOWN), else obs_0, obs_1, ... Set it to read the laws in your own names.")
    act_names: Optional[List[str]] = _doc(
        "Action names in equations; by default as obs_names, act_0, ... Set it with obs_names.")
    env: Optional[str] = _doc(
        "The environment's name, for its documented variable names; filled in from overrides.env (set it "
        "yourself only when calling the model from Python).")
    target_is_delta: bool = _doc(
        "Whether observation outputs are deltas; filled in from algorithm.target_is_delta.", True)
    learned_rewards: bool = _doc("Whether the last output is the reward; filled in from algorithm.learned_rewards.",
                                 True)
    no_delta_list: Optional[List[int]] = _doc(
        "Observation outputs that are next values, not deltas; filled in from overrides.no_delta_list.")
    obs_process_fn: Optional[str] = _doc(
        "The wrapper's obs_process_fn, if any; filled in from overrides.obs_process_fn. The inputs are then "
        "named u_0, u_1, ... in equations.")


@dataclass
class Groups:
    """The groups above, as :class:`~mbrl_symbolic.SymbolicEnsemble` takes and keeps them."""

    variables: VariablesConfig = field(default_factory=VariablesConfig)
    budget: BudgetConfig = field(default_factory=BudgetConfig)
    selection: SelectionConfig = field(default_factory=SelectionConfig)
    reuse: ReuseConfig = field(default_factory=ReuseConfig)
    backend: BackendConfig = field(default_factory=BackendConfig)
    priors: PriorsConfig = field(default_factory=PriorsConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)


GROUPS = {f.name: f.default_factory for f in fields(Groups)}

def build_groups(values: Mapping[str, Any]) -> Groups:
    """Each group from a dataclass instance, a mapping or a DictConfig (Hydra's node), or None for
    its defaults; a :class:`ConfigError` names a key that cannot work."""
    built: Dict[str, Any] = {}
    for name, cls in GROUPS.items():
        value = values.get(name)
        try:
            built[name] = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(cls), {} if value is None else value))
        except ConfigError:
            raise
        except (omegaconf.errors.OmegaConfBaseException, ValueError) as e:
            key = ".".join(filter(None, [DYNAMICS_MODEL, name, getattr(e, "full_key", None)]))
            raise ConfigError(f"{key}: {str(getattr(e, 'msg', None) or e).splitlines()[0]}") from None
    return Groups(**built)


@dataclass
class SymbolicEnsembleConfig(Groups):
    """The ``dynamics_model`` node of ``dynamics_model=symbolic``: the groups, MBRL-lib's model keys
    and the regressor node (see :class:`mbrl_symbolic.SymbolicEnsemble`)."""

    _target_: str = "mbrl_symbolic.SymbolicEnsemble"
    _recursive_: bool = False
    in_size: int = _doc("Model input size (observation + action); MBRL-lib fills it in.", MISSING)
    out_size: int = _doc("Model output size (observation + 1 if rewards are learned); MBRL-lib fills it in.", MISSING)
    device: str = _doc("Device of the constants and computations.", "cpu")
    ensemble_size: int = _doc("Members, each fitted on its own bootstrap sample.", 7)
    propagation_method: Optional[str] = _doc(
        "random_model, fixed_model, expectation or null (MBRL-lib's propagation methods).", "random_model")
    seed: int = _doc("Run seed; each fit is seeded from (seed, member, output, round).", 0)
    regressor: Any = _doc("The regressor node (symbolic_regressor group: operon, operon_paper, sindy).",
                          default_factory=dict)
    residual: Any = _doc("The residual learner node (symbolic_residual group: mlp, none), or null for laws alone.",
                         default_factory=dict)


def register_configs() -> None:
    """Stores :class:`SymbolicEnsembleConfig` in Hydra's ConfigStore as ``mbrl_symbolic/symbolic_ensemble``,
    the schema ``dynamics_model=symbolic`` composes onto."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group="mbrl_symbolic", name="symbolic_ensemble", node=SymbolicEnsembleConfig,
                                 provider="mbrl-symbolic")


def markdown_table() -> str:
    """The configuration table of docs/guide.md: every group knob as ``dynamics_model.<group>.<key>``, its default
    and its documentation, from the fields above (``python -m mbrl_symbolic.settings`` prints it)."""
    lines = ["| key | default | what it does |", "| --- | --- | --- |"]
    for group, cls in GROUPS.items():
        lines.append(f"| **`{group}`** | | {' '.join(cls.__doc__.split())} |")
        for f in fields(cls):
            default = f.default.value if isinstance(f.default, enum.Enum) else f.default
            choices = f" ({', '.join(c.value for c in _enum_of(f.type))})" if _enum_of(f.type) else ""
            text = "null" if default is None else str(default).lower() if isinstance(default, bool) else default
            lines.append(f"| `{group}.{f.name}` | `{text}`{choices} | {f.metadata['doc']} |")
    return "\n".join(lines) + "\n"


def _enum_of(t: Any) -> Optional[type]:
    for candidate in (t, *getattr(t, "__args__", ())):
        if isinstance(candidate, type) and issubclass(candidate, enum.Enum):
            return candidate
    return None


if __name__ == "__main__":
    print(markdown_table(), end="")
