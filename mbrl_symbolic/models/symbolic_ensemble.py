"""A bootstrap ensemble of symbolic world models that MBRL-lib's stock PETS trains unchanged."""
import functools
import hashlib
import logging
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import torch
from torch import nn

from mbrl.models import Ensemble

from mbrl_symbolic.backends import Backend, make_backend
from mbrl_symbolic.checks import ConfigError, check_choice, check_number
from mbrl_symbolic.evaluation import CompiledEvaluator, Evaluator, LogVariance, OutputGuard, members_with_constants
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.fitting import RoundResult, canonical_rows, fit_round, model_fit_settings
from mbrl_symbolic.regressors import RegressorCfg, checked_regressor
from mbrl_symbolic.settings import GROUPS, build_groups, cpu_count
from mbrl_symbolic.variables import model_variables

from . import propagation
from .files import ModelFiles
from .scoring import Scoring

# A group as a dataclass of mbrl_symbolic.settings, a mapping, a DictConfig (Hydra's node) or None.
GroupValue = Any
# How far beyond the training targets' range a prediction may go, in multiples of its width, before
# the guard clips it: far enough for any law that holds, close enough that no runaway value reaches
# the planner.
OUTPUT_CLIP_MARGIN = 10.0

log = logging.getLogger(__name__)

Array = Union[np.ndarray, torch.Tensor]


class SymbolicEnsemble(ModelFiles, Scoring, Ensemble):
    """An ensemble of ``ensemble_size`` members, each one expression per output, found by symbolic
    regression on the member's bootstrap sample.

    Inputs are raw ``[obs, act]`` rows of size ``in_size``; outputs ``[delta_obs (or obs), reward?]``
    rows of size ``out_size``. :meth:`fit` runs one training round on each member's rows; inside
    MBRL-lib, :meth:`update` collects the trainer's bootstrap batches and the first prediction
    after new rows calls :meth:`fit` on them (later epochs bring the same rows and fit nothing).
    Elites are ranked on the current expressions' scores on the trainer's evaluation data.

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
        variables, budget, selection, reuse, backend, priors, noise: the groups of
            :mod:`mbrl_symbolic.settings`, each a dataclass, a mapping or None (defaults).
    """

    def __init__(self, in_size: int, out_size: int, device: Union[str, torch.device], regressor: RegressorCfg,
                 ensemble_size: int = 7, propagation_method: Optional[str] = "random_model", seed: int = 0,
                 variables: GroupValue = None, budget: GroupValue = None, selection: GroupValue = None,
                 reuse: GroupValue = None, backend: GroupValue = None, priors: GroupValue = None,
                 noise: GroupValue = None):
        for key, value in (("ensemble_size", ensemble_size), ("in_size", in_size), ("out_size", out_size)):
            check_number(f"dynamics_model.{key}", value, low=1, integer=True)
        check_choice("dynamics_model.propagation_method", propagation_method, propagation.METHODS)
        given = dict(variables=variables, budget=budget, selection=selection, reuse=reuse, backend=backend,
                     priors=priors, noise=noise)
        assert set(given) == set(GROUPS)
        g = build_groups(given)
        v = g.variables
        obs_size = out_size - int(v.learned_rewards)
        if obs_size < 1 or (v.obs_process_fn is None and obs_size >= in_size):
            raise ConfigError(
                f"in_size={in_size} and out_size={out_size} (learned_rewards={v.learned_rewards}) do not describe "
                "[obs, act] -> [obs, reward?]; leave in_size/out_size unset so MBRL-lib fills them from the env.")
        super().__init__(ensemble_size, device, propagation_method, deterministic=g.noise.model is None)
        self.in_size, self.out_size, self.obs_size = in_size, out_size, obs_size
        self.regressor_cfg, self.fit_time_limit = checked_regressor(regressor, g.budget.fit_time_limit)
        self.variables = model_variables(in_size, obs_size, v.obs_names, v.act_names, v.obs_process_fn,
                                         v.target_is_delta, v.no_delta_list, v.learned_rewards, v.env)
        self.obs_names, self.act_names = self.variables.observations, self.variables.actions
        self.groups = g
        self.settings = model_fit_settings(self.regressor_cfg, g, self.variables, in_size)
        # The planner's batches use every core: the searches are idle while PETS plans.
        self.evaluator_cls = functools.partial(CompiledEvaluator, threads=cpu_count())
        self._backend: Optional[Backend] = None
        self.seed = int(seed)

        self.constants = nn.Parameter(torch.zeros(0, dtype=torch.float64, device=self.device))
        self.guard = OutputGuard(out_size, OUTPUT_CLIP_MARGIN)
        self.to(self.device)
        self.elite_models: List[int] = list(range(ensemble_size))
        self.fit_rounds = self.dropped_rows = self.time_bound_fits = 0
        self._fingerprint, self.fronts, self.errors = "", [], []  # fronts, errors: [member][output]
        self.last_round: Optional[RoundResult] = None  # the last round of this process, for reports
        self._pending: List[Tuple[np.ndarray, np.ndarray]] = []  # update's batches, not yet fitted
        self._version = 0  # counts expression changes
        # (expressions version, per-member sum of scores, number of scores) since the last update.
        self._scores: Optional[Tuple[int, torch.Tensor, int]] = None
        self._evaluator: Optional[Evaluator] = None
        self._noise: Optional[LogVariance] = None  # the noise models, if probabilistic (set below)
        zero = [[Expression.constant(0.0, in_size)] * out_size for _ in range(ensemble_size)]
        self._set_expressions(zero)
        self._noise = None if g.noise.model is None else LogVariance(zero, self.device)

    # ------------------------------------------------------------------ expressions
    def _set_expressions(self, members: List[List[Expression]]):
        evaluator = self.evaluator_cls(members)
        values = torch.tensor(evaluator.initial_constants, dtype=torch.float64, device=self.device)
        if self._evaluator is not None and evaluator.members == self._evaluator.members \
                and torch.equal(values, self.constants.detach()):
            return  # e.g. the trainer restoring the best state of this round: nothing changes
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
            if self.__dict__.get("_noise") is not None:
                self._noise.to(self.device)
        return self

    # ------------------------------------------------------------------ training
    def fit(self, x: Array, y: Array) -> "SymbolicEnsemble":
        """One training round: member m's expressions are fitted on rows ``x[m]``, targets ``y[m]``.

        Args:
            x: raw inputs, (E, N, in_size) per member, or (N, in_size) for every member alike.
            y: targets, (E, N, out_size) or (N, out_size). Rows with NaN or inf are dropped and counted.
        Returns:
            self. Raises :class:`~mbrl_symbolic.backends.FitError` when a fit fails (nothing changes).
        """
        x, y = self._members_rows(torch.as_tensor(x), torch.as_tensor(y))
        data = [canonical_rows(x[m], y[m]) for m in range(self.num_members)]
        if self._backend is None:
            self._backend = make_backend(self.groups.backend.name.value)
        previous = None
        if self.errors:  # a reward over the next observation is reused as its law over it
            laws = self.last_round.reward_laws if self.last_round is not None else []
            previous = ([row[:-1] + [laws[m]] if laws else row for m, row in enumerate(self.expressions())],
                        self.errors)
        names = [str(e.lhs) for e in self.variables.equations(self.expressions()[0])]
        result = fit_round(data, self.settings, seed=self.seed, round_index=self.fit_rounds,
                           time_limit=self.fit_time_limit, previous=previous, backend=self._backend, names=names)
        self._set_expressions(result.members)
        if self._noise is not None:
            self._noise = LogVariance(result.logvars, self.device)
        self.fronts, self.errors, self.last_round = result.fronts, result.errors, result
        self.guard.set_band(result.target_low, result.target_high, result.target_mean)
        self.fit_rounds += 1
        self.dropped_rows += result.dropped_rows
        self.time_bound_fits += result.time_bound_fits
        if self.guard.nonfinite_outputs:
            log.info("%d non-finite predictions guarded before fit %d", int(self.guard.nonfinite_outputs),
                     self.fit_rounds)
        self.guard.nonfinite_outputs.zero_()
        self._fingerprint, self._pending = _fingerprint(data), []
        return self

    def predict(self, x: Array, clip: bool = True) -> np.ndarray:
        """Every member's outputs on raw inputs ``x`` (N, in_size): (E, N, out_size) float64 means;
        ``clip=False`` gives the expressions' own values, NaN and inf included."""
        self._ensure_fitted()
        x = self._checked(torch.as_tensor(x, dtype=torch.float64), 2)
        with torch.no_grad():
            out = torch.stack([self._evaluator.member(m, x, self.constants) for m in range(self.num_members)])
            return (self.guard(out) if clip else out).cpu().numpy()

    def _members_rows(self, x: torch.Tensor, y: torch.Tensor) -> Tuple[np.ndarray, np.ndarray]:
        self._check_pair(x, y)
        if x.ndim == 2:
            x, y = x.expand(self.num_members, *x.shape), y.expand(self.num_members, *y.shape)
        return x.detach().to("cpu", torch.float64).numpy(), y.detach().to("cpu", torch.float64).numpy()

    def update(self, model_in: torch.Tensor, optimizer: Optional[torch.optim.Optimizer] = None,
               target: Optional[torch.Tensor] = None) -> Tuple[float, Dict[str, Any]]:
        """Collects a (E, B, in) / (E, B, out) bootstrap batch for the :meth:`fit` of the next
        prediction (the optimizer is unused); returns the current model's MSE on the batch."""
        self._pending.append(self._members_rows(model_in, target))
        self._scores = None
        with torch.no_grad():
            pred = self._all_members(model_in)
            return ((pred - target.to(pred.dtype)) ** 2).mean().item(), {}

    def _ensure_fitted(self):
        if not self._pending:
            return
        x = np.concatenate([p[0] for p in self._pending], axis=1)
        y = np.concatenate([p[1] for p in self._pending], axis=1)
        if _fingerprint([canonical_rows(x[m], y[m]) for m in range(self.num_members)]) == self._fingerprint:
            self._pending = []  # a later epoch of the same round
        else:
            self.fit(x, y)  # keeps the rows if it fails, to try the round again

    def _check_pair(self, model_in: torch.Tensor, target: Optional[torch.Tensor]):
        if target is None:
            raise ValueError("SymbolicEnsemble needs a target tensor (it is trained through MBRL-lib's wrapper).")
        self._checked(model_in)
        if target.shape[:-1] != model_in.shape[:-1] or target.shape[-1] != self.out_size:
            raise ValueError(f"target must have shape {tuple(model_in.shape[:-1]) + (self.out_size,)}, "
                             f"got {tuple(target.shape)}.")

    def _checked(self, x: torch.Tensor, *ndims: int) -> torch.Tensor:
        if x.ndim not in (ndims or (2, 3)) or x.shape[-1] != self.in_size:
            shapes = " or ".join(f"({'E, ' if n == 3 else ''}B, {self.in_size})" for n in (ndims or (2, 3)))
            raise ValueError(f"input must be {shapes}, got {tuple(x.shape)}.")
        if x.ndim == 3 and x.shape[0] != self.num_members:
            raise ValueError(f"3-D input must have {self.num_members} members first, got {x.shape[0]}.")
        return x

    # ------------------------------------------------------------------ prediction
    def _all_members(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in) or (E, B, in) -> guarded (E, B, out)."""
        rows = [x[m] if x.ndim == 3 else x for m in range(self.num_members)]
        return self.guard(torch.stack([self._evaluator.member(m, r, self.constants) for m, r in enumerate(rows)]))

    def forward(self, x: torch.Tensor, rng: Optional[torch.Generator] = None,  # type: ignore[override]
                propagation_indices: Optional[torch.Tensor] = None,
                use_propagation: bool = True) -> Tuple[torch.Tensor, Optional[torch.Tensor]]:
        """Predicts outputs; see the class docstring for shapes."""
        self._ensure_fitted()
        self._checked(x)
        if not use_propagation or self.propagation_method is None:
            logvar = None if self._noise is None else torch.stack(
                [self._noise.member(m, x[m] if x.ndim == 3 else x, self.guard) for m in range(self.num_members)])
            return self._all_members(x), logvar
        if self.propagation_method == "random_model":
            propagation_indices = self.sample_propagation_indices(x.shape[0], rng)
        return propagation.propagate(self.propagation_method, self._evaluator, self._noise, self.elite_models, x,
                                     self.constants, self.guard, propagation_indices)

    def sample_propagation_indices(self, batch_size: int, rng: Optional[torch.Generator] = None) -> torch.Tensor:
        """One elite position (an index into ``elite_models``) per row, shape (batch_size,)."""
        device = rng.device if rng is not None else self.device
        return torch.randint(len(self.elite_models), (batch_size,), generator=rng, device=device).to(self.device)


def _fingerprint(data: Sequence[Tuple[np.ndarray, np.ndarray]]) -> str:
    return hashlib.sha256(b"".join(x.tobytes() + y.tobytes() for x, y in data)).hexdigest()
