"""The symbolic model's settings: one typed dataclass per group a user thinks in, each knob defined
and documented once, here.

The groups are Hydra structured configs (:func:`register_configs`): ``dynamics_model=symbolic``
composes onto :class:`SymbolicEnsembleConfig`, so Hydra rejects an unknown key, a value of the
wrong type or an unknown choice while it composes the run config, before anything is built.
Value ranges are checked when a group is built (``__post_init__``), with a
:class:`~mbrl_symbolic.checks.ConfigError` that names the key. README's configuration section is
generated from the ``doc`` metadata of these fields (``tests/test_settings.py`` checks it).

Per-environment values live in ``conf/symbolic_overrides/<overrides>.yaml`` (package
``dynamics_model``), which ``dynamics_model=symbolic`` loads when it exists for the chosen
``overrides=<overrides>``; command-line values still win.
"""
import enum
from dataclasses import dataclass, field, fields
from typing import Any, List, Optional

from omegaconf import MISSING

from mbrl_symbolic.checks import ConfigError, check_number

DYNAMICS_MODEL = "dynamics_model"


def _doc(text: str, default: Any = None, **kwargs: Any) -> Any:
    if "default_factory" in kwargs:
        return field(metadata={"doc": text}, **kwargs)
    return field(default=default, metadata={"doc": text})


def _check(key: str, value: Any, low: float = 0.0, integer: bool = False, strict: bool = False,
           optional: bool = True) -> None:
    check_number(f"{DYNAMICS_MODEL}.{key}", value, low=low, integer=integer, strict=strict, optional=optional)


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
    :func:`mbrl_symbolic.fitting.round.shell_split`)."""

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


class EvaluatorName(str, enum.Enum):
    compiled = "compiled"
    torch = "torch"


@dataclass
class BudgetConfig:
    """How much searching one training round may do (the regressor's own budget, e.g. Operon's
    evaluations, is set in ``dynamics_model.regressor``)."""

    fit_time_limit: Optional[float] = _doc(
        "Wall-clock seconds one training round (all members and outputs) may take; each fit's max_time "
        "comes from it. A safety net far above a normal round; null: no limit.", 900.0)
    search_rows: Optional[int] = _doc(
        "Each search sees at most this many of a member's rows; the chosen law's constants are then fitted "
        "on all of them, so a round's cost stops growing with the data. null: all rows.", 1000)
    max_searches: Optional[int] = _doc(
        "The most searches one round runs. Where one per member and output would be more, the members share "
        "them: each output gets max(1, max_searches // outputs) searches on all members' rows together (less the "
        "held-out shell), and at least one per operator set of selection.alternative_symbols; every member "
        "chooses among their candidates on the shell and refits the law's constants on its own rows, so a "
        "round's cost stops growing with the ensemble (needs selection.holdout=shell and selection.pool=true). "
        "The default gives HalfCheetah-v4's 18 outputs one search each (a round at 1,000 rows: 117-166 s on 2 "
        "cores, docs/bench.md). null: one search per member and output.", 18)

    def __post_init__(self):
        _check("budget.fit_time_limit", self.fit_time_limit, strict=True)
        _check("budget.search_rows", self.search_rows, low=2, integer=True)
        _check("budget.max_searches", self.max_searches, low=1, integer=True)


@dataclass
class SelectionConfig:
    """How each member's expression is chosen from the search's candidates, on held-out rows."""

    rule: SelectionRule = _doc(
        "one_se: the smallest candidate within one standard error of the lowest held-out error; paired_se: "
        "the smallest candidate whose row-by-row excess error over the lowest is within its own standard "
        "error (rows that every candidate misses alike, such as a joint limit, cancel); best: the lowest "
        "held-out error; bic, mdl: the lowest criterion. paired_se by default (measured: InvertedPendulum's best "
        "episodes 567, 1000, 344 against one_se's 208, 299, 344; CartPole, the toy, noisy CartPole and textbook "
        "systems unchanged; worse than one_se in the first hour of PETS on HalfCheetah, seeds 0 and 1, and Hopper, "
        "seeds 0 and 2 (mixed in seed 1), where both rules' laws mislead the planner: docs/results.md sections "
        "15-17).",
        SelectionRule.paired_se)
    holdout: Holdout = _doc(
        "shell: the rows whose observations lie farthest from the data's centre (shell_fraction of them) are "
        "held out of the search, which stops and chooses on them, so the chosen law must hold beyond the rows "
        "it was fitted on; its constants are then refitted on all the member's rows (a Huber loss, so that the "
        "few rows a law cannot describe, such as a joint limit's, do not pull it off the rest). out_of_bag: the rows "
        "other members drew, interleaved with the member's own.", Holdout.shell)
    pool: bool = _doc(
        "Each member chooses among every member's candidates for an output (on its own held-out rows, constants "
        "then refitted on its own rows), so a law one member's search found serves all; false: its own only.",
        True)
    alternative_symbols: Optional[str] = _doc(
        "Operators (Operon symbols, comma-separated; e.g. fmin,fmax for joint limits, clips and contacts) "
        "that every other search of an output adds to regressor.allowed_symbols (odd members, or odd shared "
        "searches). The pooled choice on the held-out rows keeps a law with them only where it is the smallest "
        "within the rule's reach (a standard error), so a kink in the data becomes part of the law while "
        "smooth laws stay smooth (budget.max_searches gives each operator set a search); each round's log names "
        "the outputs whose laws leave rows they do not describe, where to try it. null: every "
        "search uses allowed_symbols (the default: measured, fmin,fmax cost the toy's reward law in one seed "
        "of three; on Hopper-v4 with paired_se they raised the median episode in 2 of 2 seeds, 154 and 178 "
        "against 51 and 81, with first rounds twice as long: docs/results.md section 18).")
    refit_candidates: bool = _doc(
        "Before the choice, refit every candidate's constants on the rows its search saw, so that each is "
        "judged on the held-out rows as it would be used (the chosen law's constants are refitted anyway); "
        "a search's few local-search steps per evaluation leave a law's constants short, and a law with the "
        "right form then loses to a larger local fit; constants the refit cannot tell from zero are then removed "
        "(docs/results.md section 23). false: candidates keep the search's constants and terms.", True)
    shell_fraction: float = _doc(
        "The fraction of the distinct rows that form the shell (with fewer than 3 such rows a round uses "
        "out_of_bag).", 0.2)
    pole_margin: Optional[float] = _doc(
        "With `div` among the symbols: pass over candidates whose divisor has a zero in the data's box "
        "widened by this fraction of its width on each side, where the planner samples. null: keep them.", 0.5)

    def __post_init__(self):
        _check("selection.pole_margin", self.pole_margin)
        check_number(f"{DYNAMICS_MODEL}.selection.shell_fraction", self.shell_fraction, low=0, high=1, strict=True,
                     strict_high=True)


@dataclass
class ReuseConfig:
    """Keeping the previous round's laws where they still hold."""

    tolerance: Optional[float] = _doc(
        "Before searching, keep last round's law (constants refitted on the member's new rows) when its "
        "held-out error is at most (1 + tolerance) x what it was in the round it was searched. null: search every "
        "output every round.", 1.0)
    min_r2: Optional[float] = _doc(
        "A law is kept only while its R2 on those held-out rows is at least this as well: below it the output "
        "is searched again on the round's data, however little the law's error grew (a law that was poor when "
        "it was found would otherwise be kept for good). null: no floor.")

    def __post_init__(self):
        _check("reuse.tolerance", self.tolerance)
        check_number(f"{DYNAMICS_MODEL}.reuse.min_r2", self.min_r2, low=0, high=1, optional=True)


@dataclass
class BackendConfig:
    """Where a round's fits run; every backend gives the same equations for the same seed."""

    name: FitBackendName = _doc(
        "serial (one fit after another, here), processes (n_jobs worker processes; set "
        "regressor.n_threads=1 then) or ray (Ray tasks on ray_address, or a local instance of n_jobs CPUs).",
        FitBackendName.serial)
    n_jobs: int = _doc("Fits at a time for processes and a local Ray instance.", 2)
    ray_address: Optional[str] = _doc("The Ray cluster to join (ray.init(address=...)); null: a local instance.")

    def __post_init__(self):
        _check("backend.n_jobs", self.n_jobs, low=1, integer=True, optional=False)


@dataclass
class PriorsConfig:
    """What the user knows about the dynamics, as equations over the variable names."""

    # Any, not Dict: OmegaConf 2.3 cannot merge a command-line mapping into a typed dict node in struct mode.
    known_equations: Optional[Any] = _doc(
        "Output name (as equations print it, without the prime; `reward`) -> its next-value equation, e.g. "
        "{x: 'x + 0.02*x_dot'}. Such outputs are not searched.")
    known_mode: KnownMode = _doc(
        "fixed: known equations as written; refit: as structures whose constants are fitted on each "
        "member's rows.", KnownMode.fixed)
    seed_equations: Optional[Any] = _doc(
        "Output name -> equations that join the search's candidates (constants refitted) before selection.")


@dataclass
class MultistepConfig:
    """Constants tuned for the planner's open-loop rollouts."""

    horizon: int = _doc(
        "More than 1: after the search, fine-tune each member's constants on open-loop rollouts of this many "
        "steps along the first two thirds of the training trajectories, the one-step error kept in the loss; "
        "kept where they roll out better on the last thirds and no out-of-bag one-step error more than "
        "doubles. Needs unbroken trajectories (overrides.validation_ratio=0); 1 fits one-step errors only.", 1)
    iterations: int = _doc("L-BFGS iterations of that fine-tuning, which bound its cost.", 50)

    def __post_init__(self):
        _check("multistep.horizon", self.horizon, low=1, integer=True, optional=False)
        _check("multistep.iterations", self.iterations, low=1, integer=True, optional=False)


@dataclass
class NoiseConfig:
    """A probabilistic ensemble, as PETS' Gaussian members (dynamics_model=symbolic_gaussian)."""

    model: Optional[NoiseModel] = _doc(
        "Each output also gets a log-variance fitted on the residuals of its mean on the member's out-of-bag "
        "rows: constant, heteroscedastic (a searched function of the inputs, kept within the range of its values "
        "on those rows, so the noise beyond the data is what the data showed) or auto (heteroscedastic where "
        "it predicts held-out residuals better). forward then returns (mean, logvar), the planner samples "
        "from it, and scores and elites use the Gaussian NLL. null: a deterministic ensemble.")
    epistemic: float = _doc(
        "With a noise model: each output's variance also grows with the distance of the input beyond the box "
        "of the member's fitted inputs (per input, in its standard deviations d), by epistemic x the target's "
        "variance x (1 - exp(-d^2/2)), so the planner's particles spread where the model has no data. 0: off "
        "(the default: 0.1 and 1 did worse on the toy and Pendulum-v1 and no better on InvertedPendulum-v4, "
        "CartPole or MountainCarContinuous-v0, docs/results.md section 28). A deterministic ensemble has no "
        "variance to add it to; its members' disagreement is its spread.", 0.0)

    def __post_init__(self):
        _check("noise.epistemic", self.epistemic, optional=False)


@dataclass
class EvaluatorConfig:
    """How predictions are computed and guarded."""

    name: EvaluatorName = _doc(
        "compiled: the planner's no-grad CPU calls run as one C function per round (the torch path where no "
        "C compiler is found); torch: traced torch graphs only.", EvaluatorName.compiled)
    threads: int = _doc(
        "Threads of the compiled path's C loop for the planner's batches (a batch is split into chunks of "
        "at least 2048 rows); 2 uses both cores of a 2-core machine, which the search leaves idle while PETS "
        "plans. The torch path uses torch_num_threads.", 2)
    output_clip_margin: float = _doc(
        "Predictions are clipped to the training targets' range widened by this many times its width "
        "(a NaN or inf becomes the target mean), so no runaway value reaches the planner.", 10.0)

    def __post_init__(self):
        _check("evaluator.threads", self.threads, low=1, integer=True, optional=False)
        _check("evaluator.output_clip_margin", self.output_clip_margin, strict=True, optional=False)


@dataclass
class VariablesConfig:
    """What the inputs and outputs are: MBRL-lib's wrapper settings and the names in equations."""

    obs_names: Optional[List[str]] = _doc(
        "Observation names in equations; null: the environment's documented names where known "
        "(mbrl_symbolic.variables.KNOWN), else obs_0, obs_1, ...")
    act_names: Optional[List[str]] = _doc("Action names in equations; null: as obs_names, act_0, ...")
    env: Optional[str] = _doc("The environment's name (overrides.env), for its variable names.")
    target_is_delta: bool = _doc("Whether observation outputs are deltas (algorithm.target_is_delta).", True)
    learned_rewards: bool = _doc("Whether the last output is the reward (algorithm.learned_rewards).", True)
    no_delta_list: Optional[List[int]] = _doc("Observation outputs that are next values, not deltas.")
    normalized_inputs: bool = _doc(
        "Whether MBRL-lib's wrapper normalises the inputs (algorithm.normalize); must be false: the model "
        "standardises itself and writes its equations in the environment's raw variables.", False)
    obs_process_fn: Optional[str] = _doc(
        "The wrapper's obs_process_fn, if any; the inputs are then named u_0, u_1, ... in equations.")
    reward_over_next_state: bool = _doc(
        "Whether a learned reward is searched over the next observation as well as [obs, act] (gymnasium's "
        "rewards mostly depend on where a step ends: a forward speed, a position), and each member then puts "
        "its own dynamics laws in for the next observation, so that the model still maps [obs, act] to the "
        "reward and the planner scores the states it predicts; equations.md shows the reward over the next "
        "observation. Needs the raw observation among the inputs (no obs_process_fn: otherwise the reward "
        "is searched over the inputs alone). false: over [obs, act].", True)

    def __post_init__(self):
        if self.normalized_inputs:
            raise ConfigError("algorithm.normalize=true: SymbolicEnsemble standardises its inputs itself and writes "
                              "its equations in the environment's raw variables; set algorithm.normalize=false.")


@dataclass
class Groups:
    """The groups above, as :class:`~mbrl_symbolic.SymbolicEnsemble` takes and keeps them."""

    variables: VariablesConfig = field(default_factory=VariablesConfig)
    budget: BudgetConfig = field(default_factory=BudgetConfig)
    selection: SelectionConfig = field(default_factory=SelectionConfig)
    reuse: ReuseConfig = field(default_factory=ReuseConfig)
    backend: BackendConfig = field(default_factory=BackendConfig)
    priors: PriorsConfig = field(default_factory=PriorsConfig)
    multistep: MultistepConfig = field(default_factory=MultistepConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    evaluator: EvaluatorConfig = field(default_factory=EvaluatorConfig)


GROUPS = {f.name: f.default_factory for f in fields(Groups)}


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
    # The run's `overrides` node, read only for the `overrides.symbolic_*` names of release 0.1.
    deprecated_overrides: Optional[Any] = None


def register_configs() -> None:
    """Stores :class:`SymbolicEnsembleConfig` in Hydra's ConfigStore as ``mbrl_symbolic/symbolic_ensemble``,
    the schema ``dynamics_model=symbolic`` composes onto."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group="mbrl_symbolic", name="symbolic_ensemble", node=SymbolicEnsembleConfig,
                                 provider="mbrl-symbolic")


def markdown_table() -> str:
    """README's configuration table: every group knob as ``dynamics_model.<group>.<key>``, its default
    and its documentation, from the fields above (``python -m mbrl_symbolic.settings`` prints it)."""
    lines = ["| key | default | what it does |", "| --- | --- | --- |"]
    for group, cls in GROUPS.items():
        lines.append(f"| **`{group}`** | | {' '.join(cls.__doc__.split())} |")
        for f in fields(cls):
            default = f.default.value if isinstance(f.default, enum.Enum) else f.default
            choices = f" ({', '.join(c.value for c in _enum_of(f.type))})" if _enum_of(f.type) else ""
            text = "null" if default is None else str(default).lower() if isinstance(default, bool) else default
            lines.append(f"| `{group}.{f.name}` | `{text}`{choices} "
                         f"| {f.metadata['doc']} |")
    return "\n".join(lines) + "\n"


def _enum_of(t: Any) -> Optional[type]:
    for candidate in (t, *getattr(t, "__args__", ())):
        if isinstance(candidate, type) and issubclass(candidate, enum.Enum):
            return candidate
    return None


if __name__ == "__main__":
    print(markdown_table(), end="")
