"""A bootstrap ensemble of symbolic world models that MBRL-lib's stock PETS trains unchanged."""
import hashlib
import json
import logging
import math
import os
import pathlib
import time
import warnings
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import hydra
import numpy as np
import omegaconf
import sympy
import torch
from torch import nn

from mbrl.models import Ensemble

from mbrl_symbolic.models.expression import ARITY, Expression, ExpressionError
from mbrl_symbolic.regressors import fitted_expression, is_operon

log = logging.getLogger(__name__)

PROPAGATION_METHODS = (None, "random_model", "fixed_model", "expectation")
FILE_FORMAT = "mbrl_symbolic.SymbolicEnsemble"
FILE_VERSION = 1
MODEL_FNAME = "symbolic_ensemble.json"
EQUATIONS_JSON = "equations.json"
EQUATIONS_MD = "equations.md"
MAX_FILE_BYTES = 64 * 2**20
OPERON_SYMBOLS = set(ARITY) - {"var", "const", "neg"} | {"constant", "variable"}

RegressorCfg = Union[Dict[str, Any], omegaconf.DictConfig]


class ModelFileError(ValueError):
    """Raised when a saved model file is missing, truncated, corrupted or not for this model."""


class SymbolicEnsemble(Ensemble):
    """An ensemble of ``ensemble_size`` members, each one expression per output, found by symbolic
    regression on the member's bootstrap sample.

    The model plugs into MBRL-lib's ``OneDTransitionRewardModel``, ``ModelTrainer``, ``ModelEnv``
    and PETS as they are. Inputs are ``[obs, act]`` rows of size ``in_size``; outputs are
    ``[delta_obs (or obs), reward?]`` rows of size ``out_size``. Training follows the trainer's
    calls: :meth:`update` only collects each member's bootstrap rows, and the first prediction
    after new rows arrived (the trainer's evaluation at the end of the first epoch) runs one
    regression per (member, output). Further epochs bring the same rows and fit nothing, so the
    number of searches per round does not depend on ``model_batch_size``, ``num_epochs_train_model``
    or ``patience``. The regressor sees standardised inputs and targets; the standardisation is
    folded back into the expressions, which are therefore functions of the raw model inputs.

    Predictions run as compiled torch closures on any device and dtype; the constants of all
    expressions form one ``nn.Parameter``, so outputs are differentiable with respect to inputs and
    constants. Outputs that are NaN or inf are replaced by the training-target mean of that output
    and counted; all outputs are clipped to the training-target range widened by
    ``output_clip_margin`` times its width, so no non-finite value reaches the planner.

    Shapes: with ``propagation_method=None`` (or ``use_propagation=False``) ``forward`` maps
    (B, in_size) or (E, B, in_size) to (E, B, out_size); with ``random_model``, ``fixed_model`` or
    ``expectation`` it maps (B, in_size) to (B, out_size), using the elite members only.

    Args:
        in_size (int): model input size (observation + action size).
        out_size (int): model output size (observation size + 1 if rewards are learned).
        device (str or torch.device): device for the constants and computations.
        regressor (dict or DictConfig): Hydra node of a scikit-learn style symbolic regressor
            (see :mod:`mbrl_symbolic.regressors`); ``random_state`` is set per fit.
        ensemble_size (int): number of members. Defaults to 7.
        propagation_method (str, optional): one of ``random_model``, ``fixed_model``,
            ``expectation`` or ``None``. Defaults to ``random_model``.
        seed (int, optional): run seed; fit ``k`` of member ``m``, output ``o`` is seeded from
            ``(seed, m, o, k)``. Defaults to 0.
        target_is_delta (bool): whether observation outputs are deltas (as MBRL-lib's wrapper).
        learned_rewards (bool): whether the last output is the reward.
        no_delta_list (list of int, optional): observation outputs that are not deltas.
        num_elites (int, optional): elites the wrapper will keep; only checked here.
        obs_names, act_names (list of str, optional): variable names used in equations.
        output_clip_margin (float): width of the clip band around the training targets, in units
            of their range. Defaults to 10.
        fit_time_limit (float, optional): wall-clock seconds one training round (all members and
            outputs) may take. Each fit's ``max_time`` is the remaining round budget shared among
            the remaining fits (rounded down to Operon's whole seconds, never above the
            regressor's own ``max_time``), so a round ends within about one generation per
            remaining fit of its limit. A fit that the limit stops depends on the machine's
            speed, so rounds it binds are not reproducible; such fits are counted and logged.
            ``None`` (the default) leaves the regressor's own budgets alone.
        deterministic (bool): must stay ``True``: the members are deterministic expressions.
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
        deterministic: bool = True,
    ):
        _check_int("dynamics_model.ensemble_size", ensemble_size, 1)
        _check_int("dynamics_model.in_size", in_size, 1)
        _check_int("dynamics_model.out_size", out_size, 1)
        if propagation_method not in PROPAGATION_METHODS:
            raise ValueError(
                f"dynamics_model.propagation_method={propagation_method!r} is not supported; "
                f"use one of {', '.join(map(str, PROPAGATION_METHODS))}."
            )
        if num_elites is not None:
            _check_int("overrides.num_elites", num_elites, 1)
            if num_elites > ensemble_size:
                raise ValueError(
                    f"overrides.num_elites={num_elites} exceeds dynamics_model.ensemble_size="
                    f"{ensemble_size}; choose num_elites between 1 and {ensemble_size}."
                )
        if not deterministic:
            raise ValueError("SymbolicEnsemble members are deterministic; set deterministic=true.")
        if not (isinstance(output_clip_margin, (int, float)) and output_clip_margin > 0):
            raise ValueError(f"dynamics_model.output_clip_margin must be > 0, got {output_clip_margin!r}.")
        if fit_time_limit is not None and (
            isinstance(fit_time_limit, bool) or not isinstance(fit_time_limit, (int, float))
            or not math.isfinite(fit_time_limit) or fit_time_limit <= 0
        ):
            raise ValueError(
                f"dynamics_model.fit_time_limit must be a positive number of seconds per training "
                f"round, or null for no limit; got {fit_time_limit!r}."
            )
        obs_size = out_size - int(learned_rewards)
        if not 1 <= obs_size < in_size:
            raise ValueError(
                f"in_size={in_size} and out_size={out_size} (learned_rewards={learned_rewards}) do not "
                "describe [obs, act] -> [obs, reward?]; leave in_size/out_size unset so MBRL-lib "
                "fills them from the environment."
            )
        super().__init__(ensemble_size, device, propagation_method, deterministic=True)
        self.in_size = in_size
        self.out_size = out_size
        self.obs_size = obs_size
        self.regressor_cfg, time_boundable = _check_regressor(regressor)
        if fit_time_limit is not None and not time_boundable:
            # Such regressors (e.g. the SINDy adapter) are bounded by their own iteration limits.
            log.warning("dynamics_model.fit_time_limit=%s is not applied: %s has no max_time parameter",
                        fit_time_limit, self.regressor_cfg._target_)
            fit_time_limit = None
        self.seed = 0 if seed is None else int(seed)
        self.target_is_delta = bool(target_is_delta)
        self.learned_rewards = bool(learned_rewards)
        self.no_delta_list = [int(i) for i in (no_delta_list or [])]
        self.output_clip_margin = float(output_clip_margin)
        self.fit_time_limit = None if fit_time_limit is None else float(fit_time_limit)
        self.time_bound_fits = 0
        self.obs_names = _names("obs_names", obs_names, obs_size, "obs")
        self.act_names = _names("act_names", act_names, in_size - obs_size, "act")

        self.constants = nn.Parameter(torch.zeros(0, dtype=torch.float64, device=self.device))
        # The largest finite double, not inf, so that the unfitted model still saves as JSON.
        big = float(np.finfo(np.float64).max)
        self.register_buffer("output_low", torch.full((out_size,), -big, dtype=torch.float64))
        self.register_buffer("output_high", torch.full((out_size,), big, dtype=torch.float64))
        self.register_buffer("output_fallback", torch.zeros(out_size, dtype=torch.float64))
        self.register_buffer("nonfinite_outputs", torch.zeros((), dtype=torch.int64))
        self.to(self.device)
        self.elite_models: List[int] = list(range(ensemble_size))
        self.fit_rounds = 0
        self.dropped_rows = 0
        self._fingerprint = ""
        self._pending: List[Tuple[np.ndarray, np.ndarray]] = []
        zero = Expression.constant(0.0, in_size)
        self._set_expressions([[zero] * out_size for _ in range(ensemble_size)])

    # ------------------------------------------------------------------ expressions
    def _set_expressions(self, members: List[List[Expression]], constants: Optional[List[float]] = None):
        """Compiles ``members[m][o]`` and stores their constants in ``self.constants``."""
        programs, values, offset = [], [], 0
        for exprs in members:
            row = []
            for expr in exprs:
                row.append(expr.compile(offset))
                values += expr.constants
                offset += len(expr.constants)
            programs.append(_stacked(row))
        values = values if constants is None else constants
        # Resizing .data keeps the Parameter object, which the trainer's optimizer holds.
        self.constants.data = torch.tensor(values, dtype=torch.float64, device=self.device)
        self._structure = members
        self._programs = programs
        self._traced: Dict[Tuple[int, torch.device, torch.dtype], Callable] = {}

    def _member_fn(self, member: int, x: torch.Tensor) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
        """Member ``member``'s outputs as one TorchScript graph, traced on first use per device and
        dtype: it runs the same torch ops as the closures, without their per-node Python calls
        (about twice as fast for the planner's batches on CPU)."""
        key = (member, x.device, x.dtype)
        fn = self._traced.get(key)
        if fn is None:
            example = (torch.zeros(2, self.in_size, dtype=x.dtype, device=x.device),
                       self.constants.detach().to(x.device, x.dtype))
            with warnings.catch_warnings():
                # torch 2.13 marks jit.trace deprecated; it still is the fastest CPU path here.
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                warnings.simplefilter("ignore", DeprecationWarning)
                fn = torch.jit.trace(self._programs[member], example, check_trace=False)
            self._traced[key] = fn
        return fn

    def __getstate__(self) -> Dict[str, Any]:
        # Traced graphs do not pickle or deep-copy; they are rebuilt on first use.
        state = super().__getstate__() if hasattr(super(), "__getstate__") else self.__dict__.copy()
        state = dict(state)
        state["_traced"] = {}
        return state

    def expressions(self) -> List[List[Expression]]:
        """The current ``[member][output]`` expressions, with the current constant values."""
        values = self.constants.detach().cpu().tolist()
        out, offset = [], 0
        for exprs in self._structure:
            row = []
            for expr in exprs:
                n = len(expr.constants)
                row.append(expr.with_constants(values[offset : offset + n]))
                offset += n
            out.append(row)
        return out

    # ------------------------------------------------------------------ training
    def _check_pair(self, model_in: torch.Tensor, target: Optional[torch.Tensor]) -> Tuple[torch.Tensor, torch.Tensor]:
        if target is None:
            raise ValueError("SymbolicEnsemble needs a target tensor (it is trained through MBRL-lib's wrapper).")
        if model_in.ndim not in (2, 3) or model_in.shape[-1] != self.in_size:
            raise ValueError(f"model input must be (B, {self.in_size}) or (E, B, {self.in_size}), got {tuple(model_in.shape)}.")
        if target.shape[:-1] != model_in.shape[:-1] or target.shape[-1] != self.out_size:
            raise ValueError(f"target must have shape {tuple(model_in.shape[:-1]) + (self.out_size,)}, got {tuple(target.shape)}.")
        if model_in.ndim == 3 and model_in.shape[0] != self.num_members:
            raise ValueError(f"3-D input must have {self.num_members} members first, got {model_in.shape[0]}.")
        return model_in, target

    def update(
        self,
        model_in: torch.Tensor,
        optimizer: Optional[torch.optim.Optimizer] = None,
        target: Optional[torch.Tensor] = None,
    ) -> Tuple[float, Dict[str, Any]]:
        """Collects a (E, B, in) / (E, B, out) bootstrap batch; the fit runs at the next prediction.

        The optimizer is not used: expressions are found by search, not by gradient steps.
        Returns the current model's MSE on the batch, as MBRL-lib's deterministic MLP does."""
        model_in, target = self._check_pair(model_in, target)
        if model_in.ndim == 2:
            model_in = model_in.expand(self.num_members, *model_in.shape)
            target = target.expand(self.num_members, *target.shape)
        x = model_in.detach().to("cpu", torch.float64).numpy()
        y = target.detach().to("cpu", torch.float64).numpy()
        self._pending.append((x, y))
        with torch.no_grad():
            pred = torch.stack([self._evaluate(m, model_in[m]) for m in range(self.num_members)])
            loss = ((pred - target.to(pred.dtype)) ** 2).mean().item()
        return loss, {}

    def _ensure_fitted(self):
        if not self._pending:
            return
        x = np.concatenate([p[0] for p in self._pending], axis=1)
        y = np.concatenate([p[1] for p in self._pending], axis=1)
        self._pending = []
        data = [_canonical_rows(x[m], y[m]) for m in range(self.num_members)]
        fingerprint = hashlib.sha256(b"".join(d[0].tobytes() + d[1].tobytes() for d in data)).hexdigest()
        if fingerprint == self._fingerprint:
            return  # the same bootstrap samples again: a later epoch of the same round
        self._fit(data)
        self._fingerprint = fingerprint

    def _fit(self, data: List[Tuple[np.ndarray, np.ndarray]]):
        """One regression per (member, output) on that member's rows."""
        start = time.perf_counter()
        deadline = None if self.fit_time_limit is None else start + self.fit_time_limit
        members, dropped, time_bound = [], 0, 0
        for m, (x, y) in enumerate(data):
            finite = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1)
            dropped += int((~finite).sum())
            x, y = x[finite], y[finite]
            if len(x) == 0:
                raise ValueError(
                    f"member {m} has no finite training transition: every row holds NaN or inf; "
                    "check the environment's observations and rewards."
                )
            row = []
            for o in range(self.out_size):
                max_time = None
                if deadline is not None:
                    remaining_fits = (self.num_members - m) * self.out_size - o
                    max_time = max(0, math.floor((deadline - time.perf_counter()) / remaining_fits))
                expr, bound = self._fit_one(x, y[:, o], m, o, max_time)
                row.append(expr)
                time_bound += bound
            members.append(row)
        if time_bound:
            log.warning(
                "%d of %d fits stopped at their share of dynamics_model.fit_time_limit=%g s; "
                "their results depend on this machine's speed", time_bound,
                self.num_members * self.out_size, self.fit_time_limit)
        self.time_bound_fits += time_bound
        if dropped:
            log.warning("dropped %d training rows with NaN or inf (all members together)", dropped)
        self.dropped_rows += dropped
        self._set_expressions(members)
        all_y = np.concatenate([y[np.isfinite(y).all(axis=1)] for _, y in data])
        low, high = all_y.min(axis=0), all_y.max(axis=0)
        width = np.maximum(high - low, 1e-6 * np.maximum(1.0, np.abs(high)))
        self.output_low.copy_(torch.from_numpy(low - self.output_clip_margin * width))
        self.output_high.copy_(torch.from_numpy(high + self.output_clip_margin * width))
        self.output_fallback.copy_(torch.from_numpy(all_y.mean(axis=0)))
        self.fit_rounds += 1
        log.info(
            "symbolic fit %d: %d members x %d outputs on %s rows in %.1f s; %d non-finite "
            "predictions guarded since the previous fit",
            self.fit_rounds, self.num_members, self.out_size,
            "/".join(str(len(d[0])) for d in data), time.perf_counter() - start,
            int(self.nonfinite_outputs.item()),
        )
        self.nonfinite_outputs.zero_()

    def _fit_one(
        self, x: np.ndarray, t: np.ndarray, member: int, output: int, max_time: Optional[int] = None,
    ) -> Tuple[Expression, bool]:
        """One search; returns the expression and whether the round's time limit stopped it."""
        t_mean, t_std = float(t.mean()), float(t.std())
        if len(t) < 2 or t_std <= 1e-12 * max(1.0, abs(t_mean)):
            log.info("member %d output %d: constant target (%d rows), no search needed", member, output, len(t))
            return Expression.constant(t_mean, self.in_size), False
        x_mean, x_std = x.mean(axis=0), x.std(axis=0)
        x_std = np.where(x_std > 1e-12, x_std, 1.0)
        seed = np.random.SeedSequence([self.seed, member, output, self.fit_rounds]).generate_state(1)[0]
        overrides: Dict[str, Any] = {"random_state": int(seed)}
        own_limit = self.regressor_cfg.get("max_time")
        if max_time is not None and (own_limit is None or max_time < own_limit):
            overrides["max_time"] = max_time
        estimator = hydra.utils.instantiate(self.regressor_cfg, **overrides)
        fit_start = time.perf_counter()
        estimator.fit((x - x_mean) / x_std, (t - t_mean) / t_std)
        bound = "max_time" in overrides and time.perf_counter() - fit_start >= overrides["max_time"]
        standardise = [
            Expression((("mul",), ("const", 1.0 / s), ("sub",), ("var", j), ("const", float(mu))), self.in_size)
            for j, (mu, s) in enumerate(zip(x_mean, x_std))
        ]
        expr = fitted_expression(estimator, self.in_size)
        return expr.substitute_inputs(standardise).affine(t_std, t_mean), bound

    # ------------------------------------------------------------------ prediction
    def _evaluate(self, member: int, x: torch.Tensor) -> torch.Tensor:
        """Member ``member`` on rows ``x`` (B, in_size), guarded: (B, out_size)."""
        return self._guard(self._member_fn(member, x)(x, self.constants.to(x.dtype)))

    def _guard(self, y: torch.Tensor) -> torch.Tensor:
        """Non-finite values -> training mean (counted), then the clip band."""
        bad = ~torch.isfinite(y)
        self.nonfinite_outputs += bad.sum()
        y = torch.where(bad, self.output_fallback.to(y.dtype), y)
        return torch.clamp(y, self.output_low.to(y.dtype), self.output_high.to(y.dtype))

    def forward(  # type: ignore[override]
        self,
        x: torch.Tensor,
        rng: Optional[torch.Generator] = None,
        propagation_indices: Optional[torch.Tensor] = None,
        use_propagation: bool = True,
    ) -> Tuple[torch.Tensor, None]:
        """Predicts outputs; see the class docstring for shapes. Returns ``(mean, None)``."""
        self._ensure_fitted()
        if x.ndim not in (2, 3) or x.shape[-1] != self.in_size:
            raise ValueError(f"input must be (B, {self.in_size}) or (E, B, {self.in_size}), got {tuple(x.shape)}.")
        if not use_propagation or self.propagation_method is None:
            if x.ndim == 3:
                if x.shape[0] != self.num_members:
                    raise ValueError(f"3-D input must have {self.num_members} members first, got {x.shape[0]}.")
                return torch.stack([self._evaluate(m, x[m]) for m in range(self.num_members)]), None
            return torch.stack([self._evaluate(m, x) for m in range(self.num_members)]), None
        if x.ndim != 2:
            raise ValueError(f"propagation {self.propagation_method!r} needs (B, {self.in_size}) input, got {tuple(x.shape)}.")
        if self.propagation_method == "expectation":
            return torch.stack([self._evaluate(m, x) for m in self.elite_models]).mean(dim=0), None
        if self.propagation_method == "random_model":
            propagation_indices = self.sample_propagation_indices(x.shape[0], rng)
        elif propagation_indices is None:
            raise ValueError("propagation_method='fixed_model' needs the propagation_indices of reset_1d().")
        if propagation_indices.shape != (x.shape[0],):
            raise ValueError(f"propagation_indices must have shape ({x.shape[0]},), got {tuple(propagation_indices.shape)}.")
        # Each row comes from one member and the guard is per element, so one guard serves all.
        c = self.constants.to(x.dtype)
        out = x.new_zeros(x.shape[0], self.out_size)
        for k, member in enumerate(self.elite_models):
            rows = (propagation_indices == k).nonzero().squeeze(1)
            if rows.numel():
                x_k = x[rows]
                out = out.index_copy(0, rows, self._member_fn(member, x_k)(x_k, c))
        return self._guard(out), None

    def sample_propagation_indices(self, batch_size: int, rng: Optional[torch.Generator] = None) -> torch.Tensor:
        """One elite position (an index into ``elite_models``) per row, shape (batch_size,)."""
        device = rng.device if rng is not None else self.device
        return torch.randint(len(self.elite_models), (batch_size,), generator=rng, device=device).to(self.device)

    def loss(self, model_in: torch.Tensor, target: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, Dict[str, Any]]:
        """Mean squared error of every member on its slice of the batch."""
        model_in, target = self._check_pair(model_in, target)
        pred, _ = self.forward(model_in, use_propagation=False)
        return ((pred - target.to(pred.dtype)) ** 2).mean(), {}

    def eval_score(self, model_in: torch.Tensor, target: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, Dict[str, Any]]:
        """Non-reduced squared error, (E, B, out_size), as ``ModelTrainer.evaluate`` expects."""
        model_in, target = self._check_pair(model_in, target)
        with torch.no_grad():
            pred, _ = self.forward(model_in, use_propagation=False)
            return (pred - target.to(pred.dtype)) ** 2, {}

    def set_elite(self, elite_indices: Sequence[int]):
        elites = [int(i) for i in elite_indices]
        if not elites or any(not 0 <= i < self.num_members for i in elites):
            raise ValueError(f"elite indices must be in [0, {self.num_members}), got {elites}.")
        self.elite_models = elites

    # ------------------------------------------------------------------ state
    def get_extra_state(self) -> Dict[str, Any]:
        return {
            "format": FILE_FORMAT,
            "version": FILE_VERSION,
            "in_size": self.in_size,
            "out_size": self.out_size,
            "ensemble_size": self.num_members,
            "members": [[e.to_json() for e in row] for row in self.expressions()],
            "elite_models": list(self.elite_models),
            "output_low": self.output_low.tolist(),
            "output_high": self.output_high.tolist(),
            "output_fallback": self.output_fallback.tolist(),
            "fit_rounds": self.fit_rounds,
            "fingerprint": self._fingerprint,
        }

    def set_extra_state(self, state: Dict[str, Any]):
        members = _parse_document(state, self.in_size, self.out_size, self.num_members)
        self._set_expressions(members)
        self.elite_models = [int(i) for i in state["elite_models"]]
        for name in ("output_low", "output_high", "output_fallback"):
            getattr(self, name).copy_(torch.tensor(state[name], dtype=torch.float64))
        self.fit_rounds = int(state["fit_rounds"])
        self._fingerprint = str(state["fingerprint"])
        self._pending = []

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # The constants' shape depends on the expressions, so rebuild them before torch copies
        # the parameter values into place.
        key = prefix + "_extra_state"
        if key in state_dict:
            self.set_extra_state(state_dict[key])
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def save(self, save_dir: Union[str, pathlib.Path]):
        """Writes the model (JSON, no pickle) and the elites' equations as JSON and Markdown."""
        self._ensure_fitted()
        save_dir = pathlib.Path(save_dir)
        _atomic_write(save_dir / MODEL_FNAME, json.dumps(self.get_extra_state(), allow_nan=False))
        report = self.equation_report()
        _atomic_write(save_dir / EQUATIONS_JSON, json.dumps(report, indent=2))
        _atomic_write(save_dir / EQUATIONS_MD, _markdown(report))
        for entry in report["members"]:
            if entry["elite"]:
                log.info("member %d equations: %s", entry["member"], "; ".join(
                    f"{lhs} = {rhs}" for lhs, rhs in entry["equations"].items()))

    def load(self, load_dir: Union[str, pathlib.Path]):
        """Loads a model written by :meth:`save`; raises :class:`ModelFileError` if it is unusable."""
        path = pathlib.Path(load_dir) / MODEL_FNAME
        try:
            if path.stat().st_size > MAX_FILE_BYTES:
                raise ModelFileError(f"{path} is larger than {MAX_FILE_BYTES} bytes")
            text = path.read_text(encoding="utf-8")
            state = json.loads(text, parse_constant=_reject_constant)
            self.set_extra_state(state)
        except ModelFileError:
            raise
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, RecursionError) as e:
            raise ModelFileError(f"cannot load symbolic model from {path}: {e}") from e

    # ------------------------------------------------------------------ equations
    def equations(self, member: Optional[int] = None, digits: Optional[int] = None) -> List[sympy.Eq]:
        """Per output, ``next_obs_i = ...`` (or ``reward = ...``) in the raw input variables.

        Args:
            member (int, optional): which member; defaults to the best elite.
            digits (int, optional): significant digits to round constants to.
        """
        self._ensure_fitted()
        member = self.elite_models[0] if member is None else int(member)
        symbols = sympy.symbols(self.obs_names + self.act_names)
        equations = []
        for o, expr in enumerate(self.expressions()[member]):
            rhs = expr.to_sympy(symbols)
            if o < self.obs_size:
                if self.target_is_delta and o not in self.no_delta_list:
                    rhs = symbols[o] + rhs
                lhs = sympy.Symbol(self.obs_names[o] + "'")
            else:
                lhs = sympy.Symbol("reward")
            if digits:
                rhs = rhs.xreplace({f: sympy.Float(f, digits) for f in rhs.atoms(sympy.Float)})
            equations.append(sympy.Eq(lhs, rhs, evaluate=False))
        return equations

    def equation_report(self, digits: int = 4) -> Dict[str, Any]:
        members = []
        for m in range(self.num_members):
            eqs = self.equations(m, digits)
            members.append({
                "member": m,
                "elite": m in self.elite_models,
                "equations": {str(e.lhs): str(e.rhs) for e in eqs},
                "latex": {sympy.latex(e.lhs): sympy.latex(e.rhs) for e in eqs},
            })
        return {"fit_rounds": self.fit_rounds, "elite_models": list(self.elite_models), "members": members}


# ---------------------------------------------------------------------- helpers
def _check_int(key: str, value: Any, low: int):
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{key} must be an integer >= {low}, got {value!r}.")


def _names(key: str, names: Optional[Sequence[str]], size: int, default: str) -> List[str]:
    if names is None:
        return [f"{default}_{i}" for i in range(size)]
    names = [str(n) for n in names]
    if len(names) != size or len(set(names)) != size or not all(n.isidentifier() for n in names):
        raise ValueError(f"{key} must list {size} distinct identifiers, got {names}.")
    return names


def _check_regressor(cfg: RegressorCfg) -> Tuple[omegaconf.DictConfig, bool]:
    """Fails early, before any fit, on a regressor node that cannot work. Returns the node and
    whether the regressor takes a ``max_time`` (seconds) budget."""
    cfg = omegaconf.OmegaConf.create(cfg if isinstance(cfg, dict) else omegaconf.OmegaConf.to_container(cfg))
    target = cfg.get("_target_")
    if not target:
        raise ValueError("dynamics_model.regressor needs a _target_, e.g. pyoperon.sklearn.SymbolicRegressor.")
    try:
        estimator = hydra.utils.instantiate(cfg)
    except Exception as e:  # hydra wraps import and argument errors alike
        raise ValueError(f"dynamics_model.regressor: cannot build {target}: {e}") from e
    for method in ("fit", "predict"):
        if not callable(getattr(estimator, method, None)):
            raise ValueError(f"dynamics_model.regressor: {target} has no {method}() method.")
    if is_operon(estimator):
        symbols = [s.strip() for s in str(estimator.allowed_symbols).split(",")]
        unknown = [s for s in symbols if s not in OPERON_SYMBOLS]
        if unknown:
            raise ValueError(
                f"dynamics_model.regressor.allowed_symbols: unknown symbol(s) {', '.join(map(repr, unknown))}; "
                f"valid symbols: {', '.join(sorted(OPERON_SYMBOLS))}."
            )
        for key in ("population_size", "generations", "max_evaluations", "n_threads"):
            value = getattr(estimator, key)
            if value is not None and (not isinstance(value, int) or value < 1):
                raise ValueError(f"dynamics_model.regressor.{key} must be a positive integer, got {value!r}.")
        for key in ("max_time", "optimizer_iterations"):
            value = getattr(estimator, key)
            if value is not None and (not isinstance(value, int) or value < 0):
                raise ValueError(f"dynamics_model.regressor.{key} must be a non-negative integer, got {value!r}.")
    return cfg, "max_time" in getattr(estimator, "get_params", dict)()


def _stacked(programs: List[Callable[[torch.Tensor, torch.Tensor], torch.Tensor]]):
    """One member's output closures as one function of ``(x, c)``, shape (B, out_size)."""
    return lambda x, c: torch.stack([f(x, c) for f in programs], dim=-1)


def _canonical_rows(x: np.ndarray, y: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """The member's bootstrap multiset in sorted order, repetition of whole epochs removed."""
    rows, counts = np.unique(np.concatenate([x, y], axis=1), axis=0, return_counts=True)
    counts = counts // np.gcd.reduce(counts)
    rows = np.repeat(rows, counts, axis=0)
    return rows[:, : x.shape[1]], rows[:, x.shape[1] :]


def _parse_document(state: Any, in_size: int, out_size: int, ensemble_size: int) -> List[List[Expression]]:
    if not isinstance(state, dict):
        raise ModelFileError("model document must be a JSON object")
    if state.get("format") != FILE_FORMAT:
        raise ModelFileError(f"not a {FILE_FORMAT} document (format={state.get('format')!r})")
    if state.get("version") != FILE_VERSION:
        raise ModelFileError(f"file version {state.get('version')!r} is not the supported version {FILE_VERSION}")
    expected = {"in_size": in_size, "out_size": out_size, "ensemble_size": ensemble_size}
    for key, value in expected.items():
        if state.get(key) != value:
            raise ModelFileError(f"file has {key}={state.get(key)!r}, this model has {key}={value}")
    members = state.get("members")
    if not isinstance(members, list) or len(members) != ensemble_size or any(
        not isinstance(row, list) or len(row) != out_size for row in members
    ):
        raise ModelFileError(f"members must be {ensemble_size} lists of {out_size} expressions")
    elites = state.get("elite_models")
    if not isinstance(elites, list) or not elites or any(
        type(i) is not int or not 0 <= i < ensemble_size for i in elites
    ):
        raise ModelFileError(f"elite_models must be a non-empty list of ints in [0, {ensemble_size})")
    for name in ("output_low", "output_high", "output_fallback"):
        values = state.get(name)
        if not isinstance(values, list) or len(values) != out_size or any(
            type(v) not in (int, float) or not math.isfinite(v) for v in values
        ):
            raise ModelFileError(f"{name} must be a list of {out_size} numbers")
    if type(state.get("fit_rounds")) is not int or not isinstance(state.get("fingerprint"), str):
        raise ModelFileError("fit_rounds must be an int and fingerprint a string")
    try:
        return [[Expression.from_json(e, in_size) for e in row] for row in members]
    except ExpressionError as e:
        raise ModelFileError(f"invalid expression: {e}") from e


def _reject_constant(name: str):
    raise ModelFileError(f"non-finite number {name} in model file")


def _atomic_write(path: pathlib.Path, text: str):
    # An interrupt mid-write leaves the previous complete file, never a truncated one.
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _markdown(report: Dict[str, Any]) -> str:
    lines = [f"# Learned equations after fit {report['fit_rounds']}", ""]
    for entry in report["members"]:
        if not entry["elite"]:
            continue
        lines += [f"## Member {entry['member']} (elite)", ""]
        lines += [f"$$ {lhs} = {rhs} $$" for lhs, rhs in entry["latex"].items()]
        lines.append("")
    return "\n".join(lines)
