"""A bootstrap ensemble of symbolic world models that MBRL-lib's stock PETS trains unchanged."""
import functools
import logging
import pathlib
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import sympy
import torch
from torch import nn

from mbrl.models import Ensemble

from mbrl_symbolic import persistence
from mbrl_symbolic.backends import Backend, make_backend
from mbrl_symbolic.checks import check_choice
from mbrl_symbolic.evaluation import CompiledEvaluator, Evaluator, LogVariance, OutputGuard, members_with_constants
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.fitting import RoundResult, canonical_rows, fit_round, model_fit_settings
from mbrl_symbolic.persistence import ModelFileError, ModelState
from mbrl_symbolic.regressors import RegressorCfg, checked_regressor
from mbrl_symbolic.residuals import (DEFAULT_LEARNER, ResidualCfg, Residuals, WithResiduals, build_learner,
                                    fit_member_residuals)
from mbrl_symbolic.settings import build_groups, cpu_count
from mbrl_symbolic.report import log_elites, markdown, report
from mbrl_symbolic.variables import model_variables

from . import propagation
from .rounds import EliteScores, PendingRows, score
from .shapes import checked, checked_pair, members_rows, observation_size

# A group as a dataclass of mbrl_symbolic.settings, a mapping, a DictConfig (Hydra's node) or None.
GroupValue = Any

log = logging.getLogger(__name__)

Array = Union[np.ndarray, torch.Tensor]


class SymbolicEnsemble(Ensemble):
    """An ensemble of ``ensemble_size`` members, each one expression per output chosen on its own held-out
    rows and fitted on its own bootstrap sample, from one search per member and output (past
    ``budget.max_searches``: a few searches per output on all members' rows, which every member shares).

    Inputs are raw ``[obs, act]`` rows of size ``in_size``; outputs ``[delta_obs (or obs), reward?]``
    rows of size ``out_size``. :meth:`fit` runs one training round on each member's rows; inside MBRL-lib,
    :meth:`update` collects the trainer's bootstrap batches and the first prediction after new rows calls
    :meth:`fit` on them (later epochs fit nothing). Elites rank on the trainer's evaluation data.

    Each member's output is its law plus a learned residual where held-out rows show the law
    leaves much unexplained, a pure law elsewhere (:mod:`mbrl_symbolic.residuals`).

    Predictions run as traced torch graphs (differentiable in inputs and constants, one
    ``nn.Parameter``) or, for the planner, one compiled C function, behind a guard that keeps NaN,
    inf and runaway values from the planner. ``forward`` maps (B, in) or (E, B, in) to (E, B, out)
    without propagation, and (B, in) to (B, out) with ``random_model``, ``fixed_model`` or
    ``expectation`` (elites only); it returns ``(mean, logvar)``, ``logvar`` None unless
    ``noise.model`` is set.

    Args:
        in_size (int), out_size (int), device: as MBRL-lib's models (filled in by MBRL-lib).
        regressor (dict or DictConfig): a regressor node (:mod:`mbrl_symbolic.regressors`).
        ensemble_size (int): members. Defaults to 7.
        propagation_method (str, optional): MBRL-lib's propagation method. Defaults to ``random_model``.
        seed (int): fit (member, output) of round r is seeded from (seed, member, output, r).
        residual (dict or DictConfig, optional): a residual learner node
            (:mod:`mbrl_symbolic.residuals`; defaults to :class:`~mbrl_symbolic.residuals.MLPLearner`),
            None for laws alone. Gaussian members' noise models (``noise.model`` set) are fitted
            on what the law and its residual leave.
        variables, budget, selection, reuse, backend, priors, noise: the groups of
            :mod:`mbrl_symbolic.settings`, each a dataclass, a mapping or None (defaults).
    """

    def __init__(self, in_size: int, out_size: int, device: Union[str, torch.device], regressor: RegressorCfg,
                 ensemble_size: int = 7, propagation_method: Optional[str] = "random_model", seed: int = 0,
                 variables: GroupValue = None, budget: GroupValue = None, selection: GroupValue = None,
                 reuse: GroupValue = None, backend: GroupValue = None, priors: GroupValue = None,
                 noise: GroupValue = None, residual: Optional[ResidualCfg] = DEFAULT_LEARNER):
        check_choice("dynamics_model.propagation_method", propagation_method, propagation.METHODS)
        g = build_groups(dict(variables=variables, budget=budget, selection=selection, reuse=reuse, backend=backend,
                              priors=priors, noise=noise))
        v = g.variables
        obs_size = observation_size(in_size, out_size, ensemble_size, v.learned_rewards, v.obs_process_fn)
        super().__init__(ensemble_size, device, propagation_method, deterministic=g.noise.model is None)
        self.in_size, self.out_size, self.obs_size = in_size, out_size, obs_size
        self.regressor_cfg, self.fit_time_limit = checked_regressor(regressor, g.budget.fit_time_limit)
        self.variables = model_variables(in_size, obs_size, v.obs_names, v.act_names, v.obs_process_fn,
                                         v.target_is_delta, v.no_delta_list, v.learned_rewards, v.env)
        self.groups = g
        self.settings = model_fit_settings(self.regressor_cfg, g, self.variables, in_size)
        # The planner's batches use every core: the searches are idle while PETS plans.
        self.evaluator_cls = functools.partial(CompiledEvaluator, threads=cpu_count())
        self._backend: Optional[Backend] = None
        self.seed = int(seed)

        self.constants = nn.Parameter(torch.zeros(0, dtype=torch.float64, device=self.device))
        self.guard = OutputGuard(out_size)
        self._learner = build_learner(residual)
        self._residuals: Optional[Residuals] = None
        self.to(self.device)
        self.elite_models: List[int] = list(range(ensemble_size))
        self.fit_rounds = self.dropped_rows = self.time_bound_fits = 0
        self.fronts, self.errors = [], []  # [member][output]
        self.last_round: Optional[RoundResult] = None  # the last round of this process, for reports
        self._pending = PendingRows(ensemble_size)
        self._version = 0  # counts expression changes
        self._scores = EliteScores(ensemble_size)
        self._evaluator: Optional[Evaluator] = None
        self._noise: Optional[LogVariance] = None  # the noise models, if probabilistic (set below)
        zero = [[Expression.constant(0.0, in_size)] * out_size for _ in range(ensemble_size)]
        self._set_expressions(zero)
        self._noise = None if g.noise.model is None else LogVariance(zero, self.device)

    # ------------------------------------------------------------------ expressions
    def _set_expressions(self, members: List[List[Expression]], residuals: Optional[Residuals] = None):
        evaluator = self.evaluator_cls(members)
        values = torch.tensor(evaluator.initial_constants, dtype=torch.float64, device=self.device)
        if self._evaluator is not None and evaluator.members == self._evaluator.members \
                and torch.equal(values, self.constants.detach()) and residuals == self._residuals:
            return  # e.g. the trainer restoring the best state of this round: nothing changes
        self._residuals = residuals
        evaluator = evaluator if residuals is None else WithResiduals(evaluator, residuals)
        # Resizing .data keeps the Parameter object, which the trainer's optimizer holds.
        self.constants.data = values
        self._evaluator = evaluator
        self._version += 1

    @property
    def evaluator(self) -> Evaluator:
        """What computes the current expressions (e.g. ``build_seconds`` of the compiled planner path)."""
        return self._evaluator

    def expressions(self) -> List[List[Expression]]:
        """The current ``[member][output]`` expressions, with the current constant values."""
        return members_with_constants(self._evaluator.members, self.constants.detach().cpu().tolist())

    def _apply(self, fn, recurse=True):
        # Module.to/cuda/cpu go through here: later refits and propagation indices follow.
        super()._apply(fn, recurse)
        if "constants" in self._parameters:  # Ensemble.__init__ moves the model before it exists
            self.device = self.constants.device
            for part in ("_noise", "_residuals"):
                if self.__dict__.get(part) is not None:
                    getattr(self, part).to(self.device)
        return self

    # ------------------------------------------------------------------ training
    def fit(self, x: Array, y: Array) -> "SymbolicEnsemble":
        """One training round: member m's expressions are fitted on raw inputs ``x[m]`` (N, in_size)
        and targets ``y[m]`` (N, out_size), or all members on ``x`` (N, in_size) and ``y`` (N,
        out_size). Rows with NaN or inf are dropped and counted. A fit that fails raises
        :class:`~mbrl_symbolic.backends.FitError` and changes nothing."""
        x, y = members_rows(torch.as_tensor(x), torch.as_tensor(y), self.in_size, self.out_size, self.num_members)
        data = [canonical_rows(x[m], y[m]) for m in range(self.num_members)]
        if self._backend is None:
            self._backend = make_backend(self.groups.backend.name.value)
        previous = None
        if self.errors:  # a reward over the next observation is reused as its law over it
            laws = self.last_round.reward_laws if self.last_round is not None else []
            previous = ([row[:-1] + [laws[m]] if laws else row for m, row in enumerate(self.expressions())],
                        self.errors)
        names = [str(e.lhs) for e in self.variables.equations(self.expressions()[0])]

        def residuals_of(members: List[List[Expression]]) -> Optional[Residuals]:
            return fit_member_residuals(self._learner, self.evaluator_cls(members), data, (self.seed, self.fit_rounds),
                                        self.device, names)

        result = fit_round(data, self.settings, seed=self.seed, round_index=self.fit_rounds,
                           time_limit=self.fit_time_limit, previous=previous, backend=self._backend, names=names,
                           correct=None if self._learner is None else residuals_of)
        residuals = result.correction
        self._set_expressions(result.members, residuals)
        if self._noise is not None:
            self._noise = LogVariance(result.logvars, self.device)
        self.fronts, self.errors, self.last_round = result.fronts, result.errors, result
        self.guard.set_band(result.target_low, result.target_high, result.target_mean,
                            None if residuals is None else residuals.margins(self.guard.margin, self._learner.band_margin))
        self.fit_rounds += 1
        self.dropped_rows += result.dropped_rows
        self.time_bound_fits += result.time_bound_fits
        if self.guard.nonfinite_outputs:
            log.info("%d non-finite predictions guarded before fit %d", self.guard.nonfinite_outputs, self.fit_rounds)
        self.guard.nonfinite_outputs.zero_()
        self._pending.fitted(data)
        return self

    def predict(self, x: Array, clip: bool = True, residuals: bool = True) -> np.ndarray:
        """Every member's outputs on raw inputs ``x`` (N, in_size): (E, N, out_size) float64 means;
        ``clip=False`` gives the expressions' own values, NaN and inf included; ``residuals=False``
        the laws alone, without the members' residuals."""
        self._ensure_fitted()
        x = checked(torch.as_tensor(x, dtype=torch.float64), self.in_size, self.num_members, 2)
        evaluator = self._evaluator.laws if isinstance(self._evaluator, WithResiduals) and not residuals \
            else self._evaluator
        with torch.no_grad():
            out = torch.stack([evaluator.member(m, x, self.constants) for m in range(self.num_members)])
            return (self.guard(out) if clip else out).cpu().numpy()

    def residual_outputs(self) -> int:
        """How many (member, output) pairs carry a residual (0: the laws alone)."""
        return 0 if self._residuals is None else int(self._residuals.keep.sum())

    def update(self, model_in: torch.Tensor, optimizer: Optional[torch.optim.Optimizer] = None,
               target: Optional[torch.Tensor] = None) -> Tuple[float, Dict[str, Any]]:
        """Collects a (E, B, in) / (E, B, out) bootstrap batch for the :meth:`fit` of the next
        prediction (the optimizer is unused); returns the current model's MSE on the batch."""
        self._pending.add(*members_rows(model_in, target, self.in_size, self.out_size, self.num_members))
        self._scores.clear()
        with torch.no_grad():
            pred = propagation.every_member(self._evaluator, None, model_in, self.constants, self.guard)[0]
            return ((pred - target.to(pred.dtype)) ** 2).mean().item(), {}

    def _ensure_fitted(self):
        rows = self._pending.take()
        if rows is not None:
            self.fit(*rows)  # keeps the rows if it fails, to try the round again

    # ------------------------------------------------------------------ prediction
    def forward(self, x: torch.Tensor, rng: Optional[torch.Generator] = None,  # type: ignore[override]
                propagation_indices: Optional[torch.Tensor] = None,
                use_propagation: bool = True) -> Tuple[torch.Tensor, Optional[torch.Tensor]]:
        """Predicts outputs; see the class docstring for shapes."""
        self._ensure_fitted()
        checked(x, self.in_size, self.num_members)
        if not use_propagation or self.propagation_method is None:
            return propagation.every_member(self._evaluator, self._noise, x, self.constants, self.guard)
        if self.propagation_method == "random_model":
            propagation_indices = self.sample_propagation_indices(x.shape[0], rng)
        return propagation.propagate(self.propagation_method, self._evaluator, self._noise, self.elite_models, x,
                                     self.constants, self.guard, propagation_indices)

    def sample_propagation_indices(self, batch_size: int, rng: Optional[torch.Generator] = None) -> torch.Tensor:
        """One elite position (an index into ``elite_models``) per row, shape (batch_size,)."""
        device = rng.device if rng is not None else self.device
        return torch.randint(len(self.elite_models), (batch_size,), generator=rng, device=device).to(self.device)

    # ------------------------------------------------------------------ MBRL-lib's trainer
    def loss(self, model_in: torch.Tensor, target: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, Dict]:
        """Mean squared error (Gaussian NLL if probabilistic) of every member on its slice of the batch."""
        checked_pair(model_in, target, self.in_size, self.out_size, self.num_members)
        return score(*self.forward(model_in, use_propagation=False), target).mean(), {}

    def eval_score(self, model_in: torch.Tensor, target: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, Dict]:
        """Non-reduced squared error (Gaussian NLL if probabilistic), (E, B, out_size), as
        ``ModelTrainer.evaluate`` expects; also recorded for :meth:`set_elite`."""
        checked_pair(model_in, target, self.in_size, self.out_size, self.num_members)
        with torch.no_grad():
            scores = score(*self.forward(model_in, use_propagation=False), target)
        self._scores.record(self._version, scores)
        return scores, {}

    def set_elite(self, elite_indices: Sequence[int]):
        """Keeps ``len(elite_indices)`` elites, best first: when the model was scored by
        :meth:`eval_score` since its expressions last changed, the members with the lowest mean of
        those scores (:class:`~mbrl_symbolic.models.rounds.EliteScores`); otherwise (e.g. a restored
        model) the given ones."""
        elites = [int(i) for i in elite_indices]
        if not elites or any(not 0 <= i < self.num_members for i in elites):
            raise ValueError(f"elite indices must be in [0, {self.num_members}), got {elites}.")
        ranked = self._scores.ranked(self._version)
        self.elite_models = elites if ranked is None else ranked[:len(elites)]

    # ------------------------------------------------------------------ state and files
    def noise_expressions(self) -> List[List[Expression]]:
        """The ``[member][output]`` log-variance expressions (empty for a deterministic ensemble)."""
        return [] if self._noise is None else self._noise.members

    def get_extra_state(self) -> Dict[str, Any]:
        g = self.guard
        state = ModelState(self.expressions(), list(self.elite_models), g.output_low.tolist(), g.output_high.tolist(),
                           g.output_fallback.tolist(), self.fit_rounds, self._pending.fingerprint, self.fronts,
                           self.errors, self.noise_expressions(),
                           None if self._residuals is None else self._residuals.to_json())
        return persistence.to_document(state, self.in_size, self.out_size)

    def set_extra_state(self, state: Dict[str, Any]):
        parsed = persistence.from_document(state, self.in_size, self.out_size, self.num_members)
        if (self._noise is not None) != bool(parsed.logvars):  # checked before anything changes
            raise ModelFileError("the file's noise model (logvars) does not fit this model: a probabilistic model "
                                 "needs one, a deterministic one must have none")
        residuals = None
        if parsed.residuals is not None:
            try:
                residuals = Residuals.from_json(parsed.residuals, self.num_members, self.in_size, self.out_size,
                                                self.device)
            except ValueError as e:
                raise ModelFileError(str(e)) from e
        self._set_expressions(parsed.members, residuals)
        self.elite_models = parsed.elite_models
        for name in ("output_low", "output_high", "output_fallback"):
            getattr(self.guard, name).copy_(torch.tensor(getattr(parsed, name), dtype=torch.float64))
        self.fit_rounds = parsed.fit_rounds
        self._pending.restored(parsed.fingerprint)
        self.fronts, self.errors = parsed.fronts, parsed.errors
        if self._noise is not None:
            self._noise = LogVariance(parsed.logvars, self.device)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # The constants' shape depends on the expressions: rebuild them before torch copies values.
        key = prefix + "_extra_state"
        if key in state_dict:
            self.set_extra_state(state_dict[key])
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def save(self, save_dir: Union[str, pathlib.Path]):
        """Writes the model (JSON, no pickle) and the equations as JSON and Markdown."""
        self._ensure_fitted()
        equations = self.equation_report()
        persistence.write_model(pathlib.Path(save_dir), self.get_extra_state(), equations, markdown(equations))
        log_elites(equations)

    def load(self, load_dir: Union[str, pathlib.Path]):
        """Loads a model written by :meth:`save`; raises :class:`ModelFileError` if it is unusable."""
        path = pathlib.Path(load_dir) / persistence.MODEL_FNAME
        try:
            self.set_extra_state(persistence.read_document(path))
        except ModelFileError as e:
            raise ModelFileError(f"{path}: {e}") from e

    def equations(self, member: Optional[int] = None, digits: Optional[int] = None) -> List[sympy.Eq]:
        """Per output, ``name' = ...`` (or ``reward = ...``) in the raw variables, of ``member`` (the
        best elite by default), constants rounded to ``digits`` significant digits if given."""
        self._ensure_fitted()
        member = self.elite_models[0] if member is None else int(member)
        return self.variables.equations(self.expressions()[member], digits or 0)

    def equation_report(self, digits: int = 4) -> Dict[str, Any]:
        """Every member's equations (text and LaTeX) and the elites, as written to ``equations.json``,
        with each output's held-out errors inside and beyond the fitted rows and each member's reward
        law over the next observation when this process fitted the model (a loaded model file holds
        neither: its reward is the composed expression)."""
        self._ensure_fitted()
        last = self.last_round
        held_out = () if last is None else (last.inside, last.beyond)
        return report(self.expressions(), self.elite_models, self.variables, self.fit_rounds, digits,
                      self.fronts, self.noise_expressions(), held_out, () if last is None else last.reward_laws,
                      self.time_bound_fits, None if self._residuals is None else self._residuals.explained())
