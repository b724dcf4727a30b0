"""A bootstrap ensemble of symbolic world models that MBRL-lib's stock PETS trains unchanged."""
import hashlib
import logging
import math
import pathlib
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import sympy
import torch
from torch import nn

from mbrl.models import Ensemble

from mbrl_symbolic import equations, persistence
from mbrl_symbolic.checks import ConfigError, check_choice, check_int, check_positive_seconds
from mbrl_symbolic.evaluation import EVALUATORS, Evaluator, LogVariance, OutputGuard
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.backends import BACKENDS, Backend, make_backend
from mbrl_symbolic.fitting import RoundResult, canonical_rows, fit_round
from mbrl_symbolic.persistence import ModelFileError, ModelState
from mbrl_symbolic.regressors import FrontEntry, RegressorCfg, check_regressor

from .settings import fit_settings

log = logging.getLogger(__name__)

PROPAGATION_METHODS = (None, "random_model", "fixed_model", "expectation")


class SymbolicEnsemble(Ensemble):
    """An ensemble of ``ensemble_size`` members, each one expression per output, found by symbolic
    regression on the member's bootstrap sample.

    The model plugs into MBRL-lib's ``OneDTransitionRewardModel``, ``ModelTrainer``, ``ModelEnv``
    and PETS as they are. Inputs are ``[obs, act]`` rows of size ``in_size``; outputs are
    ``[delta_obs (or obs), reward?]`` rows of size ``out_size``. Training follows the trainer's
    calls: :meth:`update` only collects each member's bootstrap rows, and the first prediction
    after new rows arrived (the trainer's evaluation after the first epoch) runs one training
    round (:func:`mbrl_symbolic.fitting.fit_round`). Later epochs bring the same rows and fit
    nothing. Elites are ranked on the current expressions' scores on the trainer's evaluation
    data (see :meth:`set_elite`).

    Predictions run as traced TorchScript graphs of the expressions on any device and dtype; the
    constants of all expressions form one ``nn.Parameter``, so outputs are differentiable with
    respect to inputs and constants. A NaN or inf output is replaced by the training-target mean
    of that output and counted; all outputs are clipped to the training-target range widened by
    ``output_clip_margin`` times its width, so no non-finite value reaches the planner.

    Shapes: with ``propagation_method=None`` (or ``use_propagation=False``) ``forward`` maps
    (B, in_size) or (E, B, in_size) to (E, B, out_size); with ``random_model``, ``fixed_model`` or
    ``expectation`` it maps (B, in_size) to (B, out_size), using the elite members only.

    Args:
        in_size (int): model input size (observation + action size).
        out_size (int): model output size (observation size + 1 if rewards are learned).
        device (str or torch.device): device for the constants and computations.
        regressor (dict or DictConfig): Hydra node of a regressor (see
            :mod:`mbrl_symbolic.regressors`); ``random_state`` is set per fit.
        ensemble_size (int): number of members. Defaults to 7.
        propagation_method (str, optional): ``random_model``, ``fixed_model``, ``expectation`` or
            ``None``. Defaults to ``random_model``.
        seed (int, optional): run seed; see :func:`mbrl_symbolic.fitting.fit_round`. Defaults to 0.
        target_is_delta (bool): whether observation outputs are deltas (as MBRL-lib's wrapper).
        learned_rewards (bool): whether the last output is the reward.
        no_delta_list (list of int, optional): observation outputs that are not deltas.
        num_elites (int, optional): elites the wrapper will keep; only checked here.
        obs_names, act_names (list of str, optional): variable names used in equations; by default
            the documented names of ``env`` where known
            (:data:`mbrl_symbolic.variable_names.KNOWN`), else ``obs_i`` and ``act_i``.
        output_clip_margin (float): width of the clip band around the training targets, in units
            of their range. Defaults to 10.
        fit_time_limit (float, optional): wall-clock seconds one training round may take (see
            :func:`~mbrl_symbolic.fitting.fit_round`); rounds it binds depend on the machine's
            speed. ``None`` leaves the regressor's own budgets alone.
        model_selection (str): how each expression is chosen from the regressor's candidates on the
            member's out-of-bag rows: ``one_se`` (the smallest within one standard error of the
            lowest held-out error), ``best``, ``bic`` or ``mdl``; see
            :func:`mbrl_symbolic.regressors.select_from_front`. Defaults to ``one_se``.
        pole_margin (float, optional): candidates whose divisor has a zero in the data's box widened
            by this fraction of its width on each side are passed over (see
            :func:`mbrl_symbolic.fitting.has_pole`); ``None`` keeps them. Defaults to 0.5.
        search_rows (int, optional): each search sees at most this many of a member's rows, and the
            chosen expression's constants are then fitted on all of them; ``None``: all rows.
        reuse_tolerance (float, optional): before searching, the previous round's expression is
            refitted on the member's new rows and kept if its held-out error is at most
            ``1 + reuse_tolerance`` times what it was; ``None`` searches every output every round.
        fit_backend (str): where a round's fits run: ``serial``, ``processes`` (``n_jobs`` worker
            processes) or ``ray`` (Ray tasks on the cluster at ``ray_address``, or a local instance
            of ``n_jobs`` CPUs); every backend gives the same equations for the same seed.
        n_jobs (int): fits at a time for ``processes`` and a local Ray instance.
        ray_address (str, optional): the Ray cluster to join (``ray.init(address=...)``).
        known_equations (mapping, optional): what the user knows: an output's name as
            :meth:`equations` prints it, without the prime (``x``; ``reward``), to its next-value
            equation over the input names, e.g. ``{"x": "x + 0.02*x_dot"}``. Such an output is not
            searched. Read by :func:`mbrl_symbolic.parsing.parse` (a whitelist; nothing is
            evaluated); a bad or hostile string is a configuration error.
        known_equations_mode (str): ``fixed`` uses the known equations as written; ``refit``
            uses them as structures whose constants are fitted on each member's rows.
        seed_equations (mapping, optional): output name to a list of equations that join the
            search's candidates (constants refitted) before the selection.
        multistep_horizon (int): with more than 1, each member's constants are fine-tuned after
            the search on open-loop rollouts of this many steps along the training trajectories
            (:mod:`mbrl_symbolic.fitting.multistep`); 1 (the default) fits one-step errors only.
        multistep_iterations (int): L-BFGS iterations of that fine-tuning, which bound its cost.
        noise_model (str, optional): makes the ensemble probabilistic, as PETS' Gaussian members:
            each output also gets a log-variance expression fitted on the residuals of its mean on
            the member's out-of-bag rows (:mod:`mbrl_symbolic.fitting.noise`): ``constant``,
            ``heteroscedastic`` (a searched function of the inputs) or ``auto`` (the latter where it
            predicts held-out residuals better). ``forward`` then returns ``(mean, logvar)``, the
            planner samples from it, and scores and elites use the Gaussian negative
            log-likelihood. ``None`` (the default): a deterministic ensemble scored by squared error.
        normalized_inputs (bool): whether MBRL-lib's wrapper normalises the inputs
            (``algorithm.normalize``). Must be false: the model standardises its inputs itself and
            writes its equations in the environment's raw variables.
        obs_process_fn (str, optional): the wrapper's ``obs_process_fn``, if any. The inputs are
            then the processed observation and the action, named ``u_0 ... u_{in_size-1}`` in
            equations (``act_names`` is not used).
        env (str, optional): the environment's name (``overrides.env``), for its variable names.
        evaluator (str): ``compiled`` (the planner's no-grad CPU calls run as one compiled C
            function per round, see :mod:`mbrl_symbolic.evaluation.compiled`; the torch path
            where that is unavailable) or ``torch`` (traced torch graphs only).
        deterministic (bool): whether the ensemble is deterministic: must be ``noise_model is None``.
    """

    def __init__(
        self,
        in_size: int,
        out_size: int,
        device: Union[str, torch.device],
        regressor: RegressorCfg,
        ensemble_size: int = 7,
        propagation_method: Optional[str] = "random_model",
        seed: Optional[int] = 0,
        target_is_delta: bool = True,
        learned_rewards: bool = True,
        no_delta_list: Optional[Sequence[int]] = None,
        num_elites: Optional[int] = None,
        obs_names: Optional[Sequence[str]] = None,
        act_names: Optional[Sequence[str]] = None,
        output_clip_margin: float = 10.0,
        fit_time_limit: Optional[float] = None,
        model_selection: str = "one_se",
        pole_margin: Optional[float] = 0.5,
        search_rows: Optional[int] = None,
        reuse_tolerance: Optional[float] = None,
        fit_backend: str = "serial",
        n_jobs: int = 1,
        ray_address: Optional[str] = None,
        known_equations: Optional[Mapping[str, str]] = None,
        known_equations_mode: str = "fixed",
        seed_equations: Optional[Mapping[str, Sequence[str]]] = None,
        multistep_horizon: int = 1,
        multistep_iterations: int = 50,
        noise_model: Optional[str] = None,
        normalized_inputs: bool = False,
        obs_process_fn: Optional[str] = None,
        env: Optional[str] = None,
        evaluator: str = "compiled",
        deterministic: bool = True,
    ):
        check_int("dynamics_model.ensemble_size", ensemble_size, 1)
        check_int("dynamics_model.in_size", in_size, 1)
        check_int("dynamics_model.out_size", out_size, 1)
        if propagation_method not in PROPAGATION_METHODS:
            raise ConfigError(f"dynamics_model.propagation_method={propagation_method!r} is not supported; "
                              f"use one of {', '.join(map(str, PROPAGATION_METHODS))}.")
        if num_elites is not None and check_int("overrides.num_elites", num_elites, 1) > ensemble_size:
            raise ConfigError(f"overrides.num_elites={num_elites} exceeds dynamics_model.ensemble_size="
                              f"{ensemble_size}; choose num_elites between 1 and {ensemble_size}.")
        if normalized_inputs:
            raise ConfigError("algorithm.normalize=true: SymbolicEnsemble standardises its inputs itself and writes "
                              "its equations in the environment's raw variables; set algorithm.normalize=false.")
        if isinstance(output_clip_margin, bool) or not isinstance(output_clip_margin, (int, float)) \
                or not output_clip_margin > 0:
            raise ConfigError(f"dynamics_model.output_clip_margin must be > 0, got {output_clip_margin!r}.")
        obs_size = out_size - int(learned_rewards)
        if obs_size < 1 or (obs_process_fn is None and obs_size >= in_size):
            raise ConfigError(
                f"in_size={in_size} and out_size={out_size} (learned_rewards={learned_rewards}) do not describe "
                "[obs, act] -> [obs, reward?]; leave in_size/out_size unset so MBRL-lib fills them from the env.")
        super().__init__(ensemble_size, device, propagation_method, deterministic=noise_model is None)
        self.in_size, self.out_size, self.obs_size = in_size, out_size, obs_size
        self.regressor_cfg, time_boundable = check_regressor(regressor)
        fit_time_limit = check_positive_seconds("dynamics_model.fit_time_limit", fit_time_limit, "per training round")
        if fit_time_limit is not None and not time_boundable:
            # Such regressors (e.g. the SINDy adapter) are bounded by their own iteration limits.
            log.warning("dynamics_model.fit_time_limit=%g is not applied: %s has no max_time parameter",
                        fit_time_limit, self.regressor_cfg._target_)
            fit_time_limit = None
        self.fit_time_limit = fit_time_limit
        self.variables = equations.model_variables(in_size, obs_size, obs_names, act_names, obs_process_fn,
                                                   target_is_delta, no_delta_list, learned_rewards, env)
        self.obs_names, self.act_names = self.variables.observations, self.variables.actions
        self.settings = fit_settings(
            self.regressor_cfg, self.variables, in_size, model_selection=model_selection, pole_margin=pole_margin,
            search_rows=search_rows, reuse_tolerance=reuse_tolerance, known_equations=known_equations,
            known_equations_mode=known_equations_mode, seed_equations=seed_equations,
            multistep_horizon=multistep_horizon, multistep_iterations=multistep_iterations, noise_model=noise_model)
        if bool(deterministic) != (noise_model is None):
            raise ConfigError(f"dynamics_model.deterministic={deterministic} does not fit noise_model={noise_model}: a "
                              "deterministic ensemble has no noise model (dynamics_model=symbolic), a probabilistic one "
                              "has one (dynamics_model=symbolic_gaussian).")
        check_choice("dynamics_model.fit_backend", fit_backend, BACKENDS)
        check_choice("dynamics_model.evaluator", evaluator, EVALUATORS)
        self.evaluator_cls = EVALUATORS[evaluator]
        self.fit_backend, self.ray_address = fit_backend, ray_address
        self.n_jobs = check_int("dynamics_model.n_jobs", n_jobs, 1)
        self._backend: Optional[Backend] = None
        self.seed = 0 if seed is None else int(seed)

        self.constants = nn.Parameter(torch.zeros(0, dtype=torch.float64, device=self.device))
        self.guard = OutputGuard(out_size, output_clip_margin)
        self.to(self.device)
        self.elite_models: List[int] = list(range(ensemble_size))
        self.fit_rounds = self.dropped_rows = self.time_bound_fits = 0
        self._fingerprint = ""
        self.fronts: List[List[List[FrontEntry]]] = []
        self.errors: List[List[float]] = []
        self.last_round: Optional[RoundResult] = None  # the last round of this process, for reports
        self._pending: List[Tuple[np.ndarray, np.ndarray]] = []
        self._version = 0
        # (expressions version, per-member sum of squared errors, number of scores) of the
        # evaluations since the last update; see set_elite.
        self._scores: Optional[Tuple[int, torch.Tensor, int]] = None
        self._evaluator: Optional[Evaluator] = None
        self._noise: Optional[LogVariance] = None  # the noise models, if probabilistic
        self._set_expressions([[Expression.constant(0.0, in_size)] * out_size for _ in range(ensemble_size)])
        if noise_model is not None:
            self._noise = LogVariance([[Expression.constant(0.0, in_size)] * out_size] * ensemble_size, self.device)

    # ------------------------------------------------------------------ expressions
    def _set_expressions(self, members: List[List[Expression]]):
        """Makes ``members[m][o]`` the model."""
        evaluator = self.evaluator_cls(members)
        values = torch.tensor(evaluator.initial_constants, dtype=torch.float64, device=self.device)
        if self._evaluator is not None and evaluator.members == self._evaluator.members \
                and torch.equal(values, self.constants.detach()):
            return  # e.g. the trainer restoring the best state of this round: nothing changes
        # Resizing .data keeps the Parameter object, which the trainer's optimizer holds.
        self.constants.data = values
        self._evaluator = evaluator
        self._version += 1

    def noise_expressions(self) -> List[List[Expression]]:
        """The ``[member][output]`` log-variance expressions (empty for a deterministic ensemble)."""
        return [] if self._noise is None else self._noise.members

    def expressions(self) -> List[List[Expression]]:
        """The current ``[member][output]`` expressions, with the current constant values."""
        values, offset, out = self.constants.detach().cpu().tolist(), 0, []
        for row in self._evaluator.members:
            out.append([])
            for expr in row:
                out[-1].append(expr.with_constants(values[offset: offset + len(expr.constants)]))
                offset += len(expr.constants)
        return out

    def _apply(self, fn, recurse=True):
        # Module.to/cuda/cpu go through here: later refits and propagation indices follow.
        super()._apply(fn, recurse)
        if "constants" in self._parameters:  # Ensemble.__init__ moves the model before it exists
            self.device = self.constants.device
            if self.__dict__.get("_noise") is not None:
                self._noise.to(self.device)
        return self

    # ------------------------------------------------------------------ training
    def _check_pair(self, model_in: torch.Tensor, target: Optional[torch.Tensor]):
        if target is None:
            raise ValueError("SymbolicEnsemble needs a target tensor (it is trained through MBRL-lib's wrapper).")
        self._check_input(model_in)
        if target.shape[:-1] != model_in.shape[:-1] or target.shape[-1] != self.out_size:
            raise ValueError(f"target must have shape {tuple(model_in.shape[:-1]) + (self.out_size,)}, "
                             f"got {tuple(target.shape)}.")

    def _check_input(self, x: torch.Tensor):
        if x.ndim not in (2, 3) or x.shape[-1] != self.in_size:
            raise ValueError(f"input must be (B, {self.in_size}) or (E, B, {self.in_size}), got {tuple(x.shape)}.")
        if x.ndim == 3 and x.shape[0] != self.num_members:
            raise ValueError(f"3-D input must have {self.num_members} members first, got {x.shape[0]}.")

    def update(self, model_in: torch.Tensor, optimizer: Optional[torch.optim.Optimizer] = None,
               target: Optional[torch.Tensor] = None) -> Tuple[float, Dict[str, Any]]:
        """Collects a (E, B, in) / (E, B, out) bootstrap batch; the fit runs at the next prediction.

        The optimizer is not used: expressions are found by search, not by gradient steps.
        Returns the current model's MSE on the batch, as MBRL-lib's deterministic MLP does."""
        self._check_pair(model_in, target)
        if model_in.ndim == 2:
            model_in = model_in.expand(self.num_members, *model_in.shape)
            target = target.expand(self.num_members, *target.shape)
        self._pending.append((model_in.detach().to("cpu", torch.float64).numpy(),
                              target.detach().to("cpu", torch.float64).numpy()))
        self._scores = None
        with torch.no_grad():
            pred = self._all_members(model_in)
            return ((pred - target.to(pred.dtype)) ** 2).mean().item(), {}

    def _ensure_fitted(self):
        if not self._pending:
            return
        x = np.concatenate([p[0] for p in self._pending], axis=1)
        y = np.concatenate([p[1] for p in self._pending], axis=1)
        data = [canonical_rows(x[m], y[m]) for m in range(self.num_members)]
        fingerprint = hashlib.sha256(b"".join(d[0].tobytes() + d[1].tobytes() for d in data)).hexdigest()
        if fingerprint != self._fingerprint:  # else: a later epoch of the same round
            if self._backend is None:
                self._backend = make_backend(self.fit_backend, self.n_jobs, self.ray_address)
            previous = (self.expressions(), self.errors) if self.errors else None
            self._use_round(fit_round(data, self.settings, seed=self.seed, round_index=self.fit_rounds,
                                      time_limit=self.fit_time_limit, previous=previous, backend=self._backend,
                                      names=[str(e.lhs) for e in self.variables.equations(self.expressions()[0])]))
            self._fingerprint = fingerprint
        self._pending = []  # only once the round succeeded: a failed one leaves the rows to refit

    def _use_round(self, result: RoundResult):
        self._set_expressions(result.members)
        if self._noise is not None:
            self._noise = LogVariance(result.logvars, self.device)
        self.fronts, self.errors = result.fronts, result.errors
        self.last_round = result
        self.guard.set_band(result.target_low, result.target_high, result.target_mean)
        self.fit_rounds += 1
        self.dropped_rows += result.dropped_rows
        self.time_bound_fits += result.time_bound_fits
        if self.guard.nonfinite_outputs:
            log.info("%d non-finite predictions guarded before fit %d", int(self.guard.nonfinite_outputs),
                     self.fit_rounds)
        self.guard.nonfinite_outputs.zero_()

    # ------------------------------------------------------------------ prediction
    def _all_members(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in) or (E, B, in) -> guarded (E, B, out)."""
        rows = [x[m] if x.ndim == 3 else x for m in range(self.num_members)]
        return self.guard(torch.stack([self._evaluator.member(m, r, self.constants) for m, r in enumerate(rows)]))

    def forward(self, x: torch.Tensor, rng: Optional[torch.Generator] = None,  # type: ignore[override]
                propagation_indices: Optional[torch.Tensor] = None,
                use_propagation: bool = True) -> Tuple[torch.Tensor, Optional[torch.Tensor]]:
        """Predicts outputs; see the class docstring for shapes. Returns ``(mean, logvar)``,
        ``logvar`` None for a deterministic ensemble."""
        self._ensure_fitted()
        self._check_input(x)
        if not use_propagation or self.propagation_method is None:
            return self._all_members(x), self._all_logvars(x)
        if x.ndim != 2:
            raise ValueError(f"propagation {self.propagation_method!r} needs (B, {self.in_size}) input, "
                             f"got {tuple(x.shape)}.")
        if self.propagation_method == "expectation":
            means = torch.stack([self._evaluator.member(m, x, self.constants) for m in self.elite_models])
            if self._noise is None:
                return self.guard(means.mean(dim=0)), None
            variances = torch.stack([self._noise.member(m, x, self.guard) for m in self.elite_models]).exp()
            # The moments of the elites' mixture: mean of variances plus variance of means.
            total = variances.mean(dim=0) + means.var(dim=0, unbiased=False)
            return self.guard(means.mean(dim=0)), LogVariance.bounded(torch.log(total), self.guard)
        if self.propagation_method == "random_model":
            propagation_indices = self.sample_propagation_indices(x.shape[0], rng)
        elif propagation_indices is None:
            raise ValueError("propagation_method='fixed_model' needs the propagation_indices of reset_1d().")
        elif propagation_indices.shape != (x.shape[0],) or propagation_indices.dtype.is_floating_point:
            raise ValueError(f"propagation_indices must be integers of shape ({x.shape[0]},), "
                             f"got {propagation_indices.dtype} of shape {tuple(propagation_indices.shape)}.")
        elif propagation_indices.numel() and not (0 <= propagation_indices.min() and
                                                  propagation_indices.max() < len(self.elite_models)):
            raise ValueError(f"propagation_indices must lie in [0, {len(self.elite_models)}) (positions among the "
                             "elites); sample them with reset_1d() after the last training round.")
        mean = self._evaluator.routed(self.elite_models, x, self.constants, propagation_indices, self.guard)
        if self._noise is None:
            return mean, None
        return mean, self._noise.routed(self.elite_models, x, propagation_indices, self.guard)

    def _all_logvars(self, x: torch.Tensor) -> Optional[torch.Tensor]:
        if self._noise is None:
            return None
        return torch.stack([self._noise.member(m, x[m] if x.ndim == 3 else x, self.guard) for m in range(self.num_members)])

    def sample_propagation_indices(self, batch_size: int, rng: Optional[torch.Generator] = None) -> torch.Tensor:
        """One elite position (an index into ``elite_models``) per row, shape (batch_size,)."""
        device = rng.device if rng is not None else self.device
        return torch.randint(len(self.elite_models), (batch_size,), generator=rng, device=device).to(self.device)

    def _score(self, model_in: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """Elementwise squared error, or Gaussian negative log-likelihood if probabilistic: (E, B, out)."""
        mean, logvar = self.forward(model_in, use_propagation=False)
        error = (mean - target.to(mean.dtype)) ** 2
        if logvar is None:
            return error
        return 0.5 * (math.log(2 * math.pi) + logvar + error / logvar.exp())

    def loss(self, model_in: torch.Tensor, target: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, Dict]:
        """Mean squared error (Gaussian NLL if probabilistic) of every member on its slice of the batch."""
        self._check_pair(model_in, target)
        return self._score(model_in, target).mean(), {}

    def eval_score(self, model_in: torch.Tensor, target: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, Dict]:
        """Non-reduced squared error (Gaussian NLL if probabilistic), (E, B, out_size), as
        ``ModelTrainer.evaluate`` expects; also recorded for :meth:`set_elite`."""
        self._check_pair(model_in, target)
        with torch.no_grad():
            score = self._score(model_in, target)
        if self._scores is None or self._scores[0] != self._version:
            self._scores = (self._version, torch.zeros(self.num_members, dtype=torch.float64), 0)
        version, total, count = self._scores
        self._scores = (version, total + score.double().sum(dim=(1, 2)).cpu(), count + score[0].numel())
        return score, {}

    def set_elite(self, elite_indices: Sequence[int]):
        """Keeps ``len(elite_indices)`` elites, best first.

        When the model was scored by :meth:`eval_score` since its last :meth:`update`, the elites
        are the members with the lowest mean of those scores, since the indices MBRL-lib's
        ``ModelTrainer`` passes rank each member by its best score of the round, which can belong
        to the expressions of the previous round. Otherwise (e.g. a model restored from a file)
        the given indices are kept.
        """
        elites = [int(i) for i in elite_indices]
        if not elites or any(not 0 <= i < self.num_members for i in elites):
            raise ValueError(f"elite indices must be in [0, {self.num_members}), got {elites}.")
        if self._scores is not None and self._scores[0] == self._version:
            mean = self._scores[1] / self._scores[2]
            elites = torch.argsort(mean, stable=True)[: len(elites)].tolist()
        self.elite_models = elites

    # ------------------------------------------------------------------ state
    def _state(self) -> ModelState:
        g = self.guard
        return ModelState(self.expressions(), list(self.elite_models), g.output_low.tolist(), g.output_high.tolist(),
                          g.output_fallback.tolist(), self.fit_rounds, self._fingerprint, self.fronts, self.errors,
                          self.noise_expressions())

    def get_extra_state(self) -> Dict[str, Any]:
        return persistence.to_document(self._state(), self.in_size, self.out_size)

    def set_extra_state(self, state: Dict[str, Any]):
        parsed = persistence.from_document(state, self.in_size, self.out_size, self.num_members)
        if (self._noise is not None) != bool(parsed.logvars):  # checked before anything changes
            raise ModelFileError("the file's noise model (logvars) does not fit this model: a probabilistic model "
                                 "needs one, a deterministic one must have none")
        self._set_expressions(parsed.members)
        self.elite_models = parsed.elite_models
        for name in ("output_low", "output_high", "output_fallback"):
            getattr(self.guard, name).copy_(torch.tensor(getattr(parsed, name), dtype=torch.float64))
        self.fit_rounds, self._fingerprint, self._pending = parsed.fit_rounds, parsed.fingerprint, []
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
        report = self.equation_report()
        persistence.write_model(pathlib.Path(save_dir), self.get_extra_state(), report, equations.markdown(report))
        for entry in report["members"]:
            if entry["elite"]:
                log.info("member %d equations: %s", entry["member"],
                         "; ".join(f"{lhs} = {rhs}" for lhs, rhs in entry["equations"].items()))

    def load(self, load_dir: Union[str, pathlib.Path]):
        """Loads a model written by :meth:`save`; raises :class:`ModelFileError` if it is unusable."""
        path = pathlib.Path(load_dir) / persistence.MODEL_FNAME
        try:
            self.set_extra_state(persistence.read_document(path))
        except ModelFileError as e:
            raise ModelFileError(f"{path}: {e}") from e

    # ------------------------------------------------------------------ equations
    def equations(self, member: Optional[int] = None, digits: Optional[int] = None) -> List[sympy.Eq]:
        """Per output, ``name' = ...`` (or ``reward = ...``) in the raw input variables.

        Args:
            member (int, optional): which member; defaults to the best elite.
            digits (int, optional): significant digits to round constants to.
        """
        self._ensure_fitted()
        member = self.elite_models[0] if member is None else int(member)
        return self.variables.equations(self.expressions()[member], digits or 0)

    def equation_report(self, digits: int = 4) -> Dict[str, Any]:
        """Every member's equations (text and LaTeX) and the elites, as written to ``equations.json``."""
        self._ensure_fitted()
        return equations.report(self.expressions(), self.elite_models, self.variables, self.fit_rounds, digits,
                                self.fronts, self.noise_expressions())

