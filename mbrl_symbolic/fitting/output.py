"""One output's search: standardise, search, fold back into the raw inputs, put in compact canonical
form, choose among the candidates; and the local refit of an expression's constants on new rows.

Everything here is a plain function of plain data, so a fit backend can run it in any process.
"""
import logging
import math
import time
from dataclasses import dataclass, replace
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import omegaconf
import scipy.optimize
import torch

from mbrl_symbolic import settings as schema
from mbrl_symbolic.algebra import simplified, size, terms, total
from mbrl_symbolic.evaluation import compile_expression
from mbrl_symbolic.expression import Expression, ExpressionError
from mbrl_symbolic.front import FrontEntry, select_from_front
from mbrl_symbolic.regressors import build, fitted_expression

from .noise_model import fit_noise

log = logging.getLogger(__name__)

Rows = Tuple[np.ndarray, np.ndarray]
_SELECTION, _BUDGET = schema.SelectionConfig(), schema.BudgetConfig()
_REUSE, _MULTISTEP = schema.ReuseConfig(), schema.MultistepConfig()


@dataclass(frozen=True)
class FitSettings:
    """How each output of a round is fitted. A field that stands for a ``dynamics_model`` key
    takes that key's default and meaning (:mod:`mbrl_symbolic.settings`, where each is defined
    once), so a direct caller gets the shipped behaviour; the model fills every field in from its
    config (:func:`mbrl_symbolic.models.settings.fit_settings`).

    Attributes:
        regressor: the regressor's Hydra node (see :mod:`mbrl_symbolic.regressors`).
        selection, holdout, shell_fraction, pool, pole_margin, refit_candidates: ``selection.rule``
            (a :func:`~mbrl_symbolic.front.select_from_front` rule), ``selection.holdout``
            (:func:`~mbrl_symbolic.fitting.round.shell_split`), ``selection.shell_fraction``,
            ``selection.pool`` (:mod:`mbrl_symbolic.fitting.pooling`), ``selection.pole_margin``
            (:func:`has_pole`; None keeps every candidate) and ``selection.refit_candidates``
            (:func:`fit_mean`).
        shell_inputs: the leading inputs (the observations) whose distance from the data's centre
            defines the shell; None: all inputs.
        shared_searches: with the shell held out, run this many searches per output on all
            members' rows together (less the shell) instead of one per member on its own, every
            member choosing among their candidates and refitting on its own rows; None: one
            search per member (``budget.max_searches`` sets it).
        operator_sets: per search, in turn (member ``m``'s, or shared search ``k``'s, is entry
            ``m`` or ``k`` modulo their number), the regressor's ``allowed_symbols``; None in it:
            the regressor's own. Empty: every search uses the regressor's own
            (``selection.alternative_symbols`` sets it).
        search_rows: ``budget.search_rows``: the chosen expression's constants are then refitted
            on all rows (:func:`refit_constants`).
        reuse_tolerance, reuse_min_r2: ``reuse.tolerance`` and ``reuse.min_r2`` (:func:`reuse`).
        known: per output, an expression the user gave (used instead of a search), or None.
        refit_known: whether a known expression's constants are refitted on each member's rows.
        seeds: per output, expressions the user suggests: their refitted forms join the
            search's candidates before one is chosen.
        multistep_horizon, multistep_iterations: ``multistep.horizon`` and ``multistep.iterations``
            (:mod:`mbrl_symbolic.fitting.multistep`).
        multistep_windows: the most rollout windows that fine-tuning uses, which bounds its cost.
        delta: per observation output, whether it is a change of the observation (rollouts
            need it).
        reward_over_next_state: ``variables.reward_over_next_state`` where it applies (a learned
            reward, raw observations first among the inputs): the reward is searched over the inputs
            and the next observation, then each member's dynamics laws are put in for the latter
            (:func:`~mbrl_symbolic.fitting.round.fit_round`).
        noise_model: ``noise.model``'s value: ``constant``, ``heteroscedastic`` or ``auto`` to fit
            each output's log-variance on the residuals (:mod:`mbrl_symbolic.fitting.noise_model`);
            None: a deterministic model.
        noise_regressor: the regressor of heteroscedastic noise models (a smaller budget).
    """

    regressor: omegaconf.DictConfig
    selection: str = _SELECTION.rule.value
    holdout: str = _SELECTION.holdout.value
    shell_fraction: float = _SELECTION.shell_fraction
    shell_inputs: Optional[int] = None
    pool: bool = _SELECTION.pool
    shared_searches: Optional[int] = None
    operator_sets: Tuple[Optional[str], ...] = ()
    pole_margin: Optional[float] = _SELECTION.pole_margin
    search_rows: Optional[int] = _BUDGET.search_rows
    reuse_tolerance: Optional[float] = _REUSE.tolerance
    reuse_min_r2: Optional[float] = _REUSE.min_r2
    known: Tuple[Optional[Expression], ...] = ()
    refit_known: bool = False
    seeds: Tuple[Tuple[Expression, ...], ...] = ()
    multistep_horizon: int = _MULTISTEP.horizon
    multistep_iterations: int = _MULTISTEP.iterations
    multistep_windows: int = 256
    delta: Tuple[bool, ...] = ()
    reward_over_next_state: bool = False
    refit_candidates: bool = _SELECTION.refit_candidates
    noise_model: Optional[str] = None
    noise_regressor: Optional[omegaconf.DictConfig] = None


@dataclass
class OutputFit:
    """One output's result: the expression over the raw inputs, the candidates it was chosen from
    (raw inputs, held-out errors in the target's units), its own held-out mean squared error (NaN
    without held-out rows), whether the time limit stopped the search, whether the previous
    round's expression was kept, the fit's wall-clock seconds, the log-variance expression of
    its noise model (None for a deterministic model; the round fits it, :func:`fit_noise_model`),
    and the chosen law's mean squared errors, before any refit on the held-out rows, on unseen
    rows among the fitted ones (``inside``) and on the rows beyond them (``beyond``, NaN unless
    the shell was held out). A kept law's ``reference`` is the held-out error it had in the round
    it was searched, which the next round's :func:`reuse` compares against."""

    expression: Expression
    front: List[FrontEntry]
    error: float
    time_bound: bool = False
    reused: bool = False
    reference: float = math.nan
    seconds: float = 0.0
    logvar: Optional[Expression] = None
    inside: float = math.nan
    beyond: float = math.nan


def whole_seconds(seconds: float) -> int:
    """A fit's time budget: ``seconds`` floored to whole seconds (regressors' ``max_time`` is an
    int), at least 1. A budget of 0 would stop every search after its first piece and report it
    as stopped by the time limit, however fast it was."""
    return max(1, math.floor(seconds))


def fit_output(x: np.ndarray, t: np.ndarray, settings: FitSettings, random_state: int,
               max_time: Optional[int] = None, held_out: Optional[Rows] = None,
               previous: Optional[Tuple[Expression, float]] = None, output: int = 0,
               beyond: Optional[Rows] = None, symbols: Optional[str] = None) -> OutputFit:
    """:func:`fit_mean`, with ``inside`` filled in where no rows lie ``beyond`` the fit (its
    held-out rows are then the ones inside)."""
    fit = fit_mean(x, t, settings, random_state, max_time, held_out, previous, output, beyond, symbols)
    if beyond is None:
        fit.inside = fit.error
    return fit


def fit_noise_model(expr: Expression, rows: Rows, own: Rows, settings: FitSettings, random_state: int,
                    max_time: Optional[int] = None) -> Expression:
    """The log-variance expression of ``expr``'s residuals (:func:`~mbrl_symbolic.fitting.noise_model.fit_noise`
    with ``settings.noise_model``) on the held-out ``rows`` ``(x (M, D), t (M,))``, or on the
    member's ``own`` training rows when fewer than 2 are held out or none has a finite residual."""
    if len(rows[1]) < 2:
        rows = own
    residuals = rows[1] - values(expr, rows[0])
    finite = np.isfinite(residuals)  # the guard replaces non-finite predictions; they say nothing of noise
    if not finite.any():
        rows = own
        residuals = rows[1] - values(expr, rows[0])
        finite = np.isfinite(residuals)
    # The round's search settings, less the mean's own priors (they name the mean's outputs).
    noise_settings = replace(settings, regressor=settings.noise_regressor or settings.regressor, known=(), seeds=())

    def search(xa: np.ndarray, za: np.ndarray, val: Rows) -> Expression:
        return fit_mean(xa, za, noise_settings, random_state, max_time, val).expression

    floor = 1e-12 * max(float(np.var(own[1])), 1e-300)
    return fit_noise(settings.noise_model, rows[0][finite], residuals[finite], search, values, floor)


def fit_mean(x: np.ndarray, t: np.ndarray, settings: FitSettings, random_state: int,
             max_time: Optional[int] = None, held_out: Optional[Rows] = None,
             previous: Optional[Tuple[Expression, float]] = None, output: int = 0,
             beyond: Optional[Rows] = None, symbols: Optional[str] = None) -> OutputFit:
    """Fits output ``output``'s target ``t`` (N,) over inputs ``x`` (N, D), both finite, with
    optional held-out rows ``(x_val (M, D), t_val (M,))``, unseen rows among ``x``'s: the user's
    known expression if there is one (constants refitted if ``settings.refit_known``), else the
    previous round's ``(expression, held-out error)`` if :func:`reuse` keeps it, else one search.
    When the regressor returns candidates (``front_``), each is put in raw inputs and compact
    canonical form (with ``settings.refit_candidates`` and held-out rows, its constants refitted on
    the search's rows and its held-out error measured again), the user's seed expressions for this
    output join them, and one is chosen by ``settings.selection`` on the sizes a reader sees,
    passing over candidates with poles. A search uses the regressor's ``allowed_symbols``, or
    ``symbols`` where given.

    With rows ``beyond`` the ones of ``x`` (the shell of :func:`~mbrl_symbolic.fitting.round.shell_split`),
    those take the held-out rows' part in the search, the reuse and the choice; the round refits
    the chosen law's constants on all the member's rows once every member has chosen
    (:func:`~mbrl_symbolic.fitting.round.fit_round`), so that no candidate has seen the shell when
    the members choose."""
    if beyond is not None:
        fit = fit_mean(x, t, settings, random_state, max_time, beyond, previous, output, symbols=symbols)
        fit.inside, fit.beyond = mse(fit.expression, held_out), fit.error
        return fit
    begin = time.perf_counter()
    known = settings.known[output] if output < len(settings.known) else None
    if known is not None:
        expr = refit_constants(known, x, t) if settings.refit_known else known
        return OutputFit(expr, [FrontEntry(expr, size(expr), mse(expr, held_out))], mse(expr, held_out),
                         seconds=time.perf_counter() - begin)
    if previous is not None and settings.reuse_tolerance is not None and held_out is not None:
        kept = reuse(previous[0], previous[1], x, t, held_out, settings.reuse_tolerance, settings.reuse_min_r2)
        if kept is not None:
            kept.seconds = time.perf_counter() - begin
            return kept
    n_inputs = x.shape[1]
    t_mean, t_std = float(t.mean()), float(t.std())
    if len(t) < 2 or t_std <= 1e-12 * max(1.0, abs(t_mean)):
        constant = Expression.constant(t_mean, n_inputs)
        return OutputFit(constant, [FrontEntry(constant, 1)], mse(constant, held_out), seconds=time.perf_counter() - begin)
    rng = np.random.default_rng(random_state)
    x_s, t_s = _subsample(x, t, settings.search_rows, rng)
    val = None if held_out is None or not len(held_out[1]) else _subsample(*held_out, settings.search_rows, rng)
    x_mean, x_std = x_s.mean(axis=0), x_s.std(axis=0)
    x_std = np.where(x_std > 1e-12, x_std, 1.0)
    overrides: Dict[str, Any] = {"random_state": random_state}
    if symbols is not None:
        overrides["allowed_symbols"] = symbols
    own_limit = settings.regressor.get("max_time")
    if max_time is not None and (own_limit is None or max_time < own_limit):
        overrides["max_time"] = max_time
    estimator = build(settings.regressor, **overrides)
    eval_set = None if val is None else ((val[0] - x_mean) / x_std, (val[1] - t_mean) / t_std)
    start = time.perf_counter()
    estimator.fit((x_s - x_mean) / x_std, (t_s - t_mean) / t_std, eval_set=eval_set)
    bound = "max_time" in overrides and time.perf_counter() - start >= overrides["max_time"]
    log.debug("fit on %d rows (%d held out): %s", len(x_s), 0 if val is None else len(val[1]),
              getattr(estimator, "stats_", None))
    standardise = [
        Expression((("mul",), ("const", 1.0 / s), ("sub",), ("var", j), ("const", float(mu))), n_inputs)
        for j, (mu, s) in enumerate(zip(x_mean, x_std))
    ]
    check = x_s if val is None else np.concatenate([x_s, val[0]])

    def raw(expr: Expression) -> Expression:
        return compact(expr.substitute_inputs(standardise).affine(t_std, t_mean), check, t_std)

    front = [FrontEntry(raw(e.expression), 0, e.error * t_std**2, e.se * t_std**2, e.criteria)
             for e in getattr(estimator, "front_", [])]
    if settings.refit_candidates and val is not None:
        # Operon's few local-search steps per evaluation leave constants short of their optimum,
        # and the chosen law's constants are refitted anyway: each candidate is judged refitted,
        # without the constants its rows cannot tell from zero (here, so that the members that
        # choose it share its form).
        front = [FrontEntry.scored(refitted, 0, (values(refitted, val[0]) - val[1]) ** 2, e.criteria)
                 for e in front
                 for refitted in [without_negligible_constants(refit_constants(e.expression, x_s, t_s), x_s, t_s)]]
    seeds = settings.seeds[output] if output < len(settings.seeds) else ()
    if seeds and not front:  # a regressor without candidates: its own result is one
        front = [FrontEntry(raw(fitted_expression(estimator)), 0)]
    for seed_expression in seeds:
        front.append(FrontEntry(refit_constants(seed_expression, x_s, t_s), 0))
    if seeds and val is not None:  # score them all alike on the held-out rows
        front = [FrontEntry.scored(e.expression, 0, (values(e.expression, val[0]) - val[1]) ** 2, e.criteria)
                 if math.isnan(e.error) else e for e in front]
    if front:
        for entry in front:
            entry.size = size(entry.expression)
        front.sort(key=lambda e: (e.size, e.error))
        candidates = front
        if settings.pole_margin is not None:
            low, high = check.min(axis=0), check.max(axis=0)
            box = (low - settings.pole_margin * (high - low), high + settings.pole_margin * (high - low))
            candidates = [e for e in front if not has_pole(e.expression, box, random_state)] or front
        errors = None
        if settings.selection == "paired_se" and val is not None:  # the rule compares them row by row
            errors = squared_errors(candidates, val)
            candidates = [FrontEntry.scored(e.expression, e.size, row, e.criteria) for e, row in zip(candidates, errors)]
        expr = candidates[select_from_front(candidates, settings.selection, errors)].expression
    else:
        expr = raw(fitted_expression(estimator))
        front = [FrontEntry(expr, size(expr))]
    if len(t_s) < len(t):  # the search saw a sample: its constants come from all rows
        refitted = refit_constants(expr, x, t)
        front, expr = with_refit(front, expr, refitted), refitted
    return OutputFit(expr, front, mse(expr, held_out), bound, seconds=time.perf_counter() - begin)


def with_refit(front: List[FrontEntry], chosen: Expression, refitted: Expression) -> List[FrontEntry]:
    """``front`` with the chosen candidate shown with its refitted constants (its held-out scores
    are the ones it was chosen by), so that the law a reader sees is among its candidates."""
    return [replace(e, expression=refitted) if e.expression == chosen else e for e in front]


def reuse(expr: Expression, error: float, x: np.ndarray, t: np.ndarray, held_out: Rows, tolerance: float,
          min_r2: Optional[float] = None) -> Optional[OutputFit]:
    """The previous round's ``expr``, constants refitted on ``x``, ``t``, if its error on the new
    held-out rows is at most ``(1 + tolerance)`` times ``error`` plus ``1e-12`` of the target's
    variance (an exact law's round-off); else None. ``error`` is the law's held-out error in the
    round it was searched, carried by every round that keeps it (``OutputFit.reference``): measured
    against last round's error instead, a law could drift by ``(1 + tolerance)`` every round and be
    kept for ever while each round's data move past it. With ``min_r2``, the new error must also be
    at most ``1 - min_r2`` of the held-out targets' variance (with the same round-off): the relative
    test alone keeps a law that was poor when it was found for as long as it stays as poor."""
    if not len(held_out[1]) or not math.isfinite(error):
        return None
    refitted = refit_constants(expr, x, t)
    new_error = mse(refitted, held_out)
    floor = math.inf if min_r2 is None else (1 - min_r2) * float(np.var(held_out[1]))
    if new_error <= min((1 + tolerance) * error, floor) + 1e-12 * float(np.var(t)):
        return OutputFit(refitted, [FrontEntry(refitted, size(refitted), new_error)], new_error, reused=True,
                         reference=error)
    return None


# Huber's threshold in robust standard deviations of a law's residuals: at 3 it keeps 99.96 % of
# least squares' efficiency under Gaussian noise; the floor, as a fraction of the target's standard
# deviation, counts every residual of a law that is exact to round-off in full.
HUBER_SCALE, HUBER_FLOOR = 3.0, 1e-3


# Rows a law does not describe: those beyond Huber's threshold hold at least this share of its
# squared residual (under Gaussian noise, 3 %; a law off on 2 % of rows, InvertedPendulum's at its
# rail, 97-100 %), and that residual is at least this fraction of the target's variance (below it
# the law serves the planner as it is).
KINK_SHARE, KINK_NMSE = 0.5, 1e-3


def huber_scale(residuals: np.ndarray, t: np.ndarray) -> float:
    """Huber's threshold for a law's ``residuals`` on targets ``t``: ``HUBER_SCALE`` robust standard
    deviations (1.4826 x their median absolute value), at least ``HUBER_FLOOR`` of the target's."""
    return max(HUBER_SCALE * 1.4826 * float(np.median(np.abs(residuals))), HUBER_FLOOR * float(np.std(t)))


def undescribed_fraction(expr: Expression, x: np.ndarray, t: np.ndarray) -> float:
    """The fraction of the rows of ``t`` (N,) on ``x`` (N, D) that ``expr`` does not describe, as a
    smooth law leaves a joint limit's or a contact's: the rows beyond Huber's threshold
    (:func:`huber_scale`, what :func:`refit_constants` leaves off them), where they hold at least
    ``KINK_SHARE`` of the squared residual and that residual is at least ``KINK_NMSE`` of the
    target's variance; else 0. A law exact to round-off, or whose residuals are its data's noise,
    leaves none."""
    residuals = values(expr, x) - t
    residuals = residuals[np.isfinite(residuals)]  # the guard replaces non-finite predictions
    total_sq, variance = float(residuals @ residuals), float(np.var(t))
    if len(residuals) < 3 or not variance > 0 or total_sq < KINK_NMSE * len(residuals) * variance:
        return 0.0
    beyond = residuals[np.abs(residuals) > huber_scale(residuals, t)]
    return len(beyond) / len(residuals) if float(beyond @ beyond) >= KINK_SHARE * total_sq else 0.0


def refit_constants(expr: Expression, x: np.ndarray, t: np.ndarray) -> Expression:
    """``expr`` with its constants refitted to ``t`` (N,) on ``x`` (N, D), or ``expr`` itself when
    that does not lower the loss or leaves a non-finite prediction. The loss is Huber's (scipy's
    trust-region reflective least squares from the current values, at most 50 evaluations): squared
    for residuals up to ``HUBER_SCALE`` robust standard deviations of ``expr``'s own residuals
    (1.4826 x their median absolute value, at least ``HUBER_FLOOR`` of the target's), linear beyond.
    A few rows that the law cannot describe, such as a joint limit's or a contact's, then no longer
    pull its constants away from the rows it does describe (under squares, InvertedPendulum's 3-7 %
    of rows at its rail made a linear velocity law's error on the others 90-22,000x larger:
    docs/results.md section 24); where every residual is within the scale, the fit is least squares."""
    k = len(expr.constants)
    if k == 0 or len(t) < 1:
        return expr
    program = compile_expression(expr, 0)
    rows, target = torch.as_tensor(x, dtype=torch.float64), torch.as_tensor(t, dtype=torch.float64)

    def residual(c: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return (program(rows, torch.from_numpy(c)) - target).numpy()

    columns = np.arange(k)

    def jacobian(c: np.ndarray) -> np.ndarray:
        # Central differences, all 2k shifted constant vectors in one batched pass: about 10x
        # cheaper than forward-mode autodiff through the closures, and accurate to ~1e-10.
        step = 6e-6 * np.maximum(1.0, np.abs(c))
        shifted = np.repeat(c[:, None], 2 * k, axis=1)
        shifted[columns, columns] += step
        shifted[columns, k + columns] -= step
        with torch.no_grad():
            shifted_values = program(rows, torch.from_numpy(shifted)).numpy()
        return ((shifted_values[:k] - shifted_values[k:]) / (2 * step[:, None])).T

    start = np.asarray(expr.constants, dtype=np.float64)
    before = residual(start)
    if not np.isfinite(before).all():
        return expr
    scale = huber_scale(before, t)
    if not scale > 0:  # the law is exact on rows of one value: nothing to refit
        return expr

    def loss(r: np.ndarray) -> float:
        a = np.abs(r) / scale
        return float(np.sum(np.where(a <= 1, a * a, 2 * a - 1)))

    try:
        # From a law that still holds this converges in a few steps; the cap bounds a round's cost
        # where it does not (each step costs a Jacobian of all rows). Trust-region reflective, not
        # "lm": scipy 1.17's MINPACK gives other steps from the same residuals and Jacobian from
        # one call to the next, so on an ill-conditioned law the same rows gave other constants.
        fit = scipy.optimize.least_squares(residual, start, jac=jacobian, method="trf", max_nfev=50, loss="huber",
                                           f_scale=scale)
    except (ValueError, np.linalg.LinAlgError):
        return expr
    after = residual(fit.x)
    if not np.isfinite(after).all() or loss(after) >= loss(before):
        return expr
    return expr.with_constants(fit.x.tolist())


def without_negligible_constants(expr: Expression, x: np.ndarray, t: np.ndarray) -> Expression:
    """``expr`` without the constants that its fit to ``t`` (N,) on ``x`` (N, D) cannot tell from
    zero, e.g. the ``3.6e-8`` and ``5.7e-9`` that a refit leaves in
    ``exp(3.6e-8 s + |0.3333 s - 2.8e-8|) sin(6.283 s - 1.571) + 5.7e-9``, which then reads
    ``exp(|0.3333 s|) sin(6.283 s - 1.571)``. A constant is a candidate when setting it alone to
    zero moves the law's values on the rows by at most 1e-4 of the target's standard deviation.
    The candidates are set to zero together, and only if the mean squared error on the rows grows
    by at most 1e-12 of the target's variance (round-off, whatever the noise), so a small
    constant that the data resolve stays; the law is then put in compact form and its other
    constants refitted."""
    k, scale = len(expr.constants), float(np.std(t)) if len(t) else 0.0
    if k == 0 or len(t) < 2 or not scale > 0:
        return expr
    program = compile_expression(expr, 0)
    rows = torch.as_tensor(x, dtype=torch.float64)
    start = np.asarray(expr.constants, dtype=np.float64)
    each = np.repeat(start[:, None], k, axis=1)
    each[np.arange(k), np.arange(k)] = 0.0  # column j: the law with constant j set to zero
    with np.errstate(all="ignore"), torch.no_grad():
        base = program(rows, torch.from_numpy(start)).numpy()
        moved = np.abs(program(rows, torch.from_numpy(each)).numpy() - base)
        moved = np.where(np.isfinite(moved), moved, np.inf).max(axis=1)
        negligible = (start != 0.0) & (moved <= 1e-4 * scale)
        if not negligible.any() or not np.isfinite(base).all():
            return expr
        zeroed = np.where(negligible, 0.0, start)
        before, after = base - t, program(rows, torch.from_numpy(zeroed)).numpy() - t
    if not np.isfinite(after).all() or after @ after > before @ before + 1e-12 * len(t) * scale**2:
        return expr
    pruned = compact(expr.with_constants(zeroed.tolist()), x, scale)
    if len(pruned.constants) >= k:  # no node form without them: the law stays as it is
        return expr
    return refit_constants(pruned, x, t)


def _subsample(x: np.ndarray, t: np.ndarray, limit: Optional[int], rng: np.random.Generator) -> Rows:
    if limit is None or len(t) <= limit:
        return x, t
    index = np.sort(rng.choice(len(t), size=limit, replace=False))
    return x[index], t[index]


def mse(expr: Expression, rows: Optional[Rows]) -> float:
    if rows is None or not len(rows[1]):
        return math.nan
    return float(np.mean((values(expr, rows[0]) - rows[1]) ** 2))


def has_pole(expr: Expression, box: Tuple[np.ndarray, np.ndarray], seed: int, samples: int = 4096) -> bool:
    """Whether a divisor of ``expr`` changes sign or comes within 1e-6 of its own scale of zero
    at ``samples`` uniform points of ``box`` (low (D,), high (D,)): a pole where the planner may
    sample."""
    denominators = expr.denominators()
    if not denominators:
        return False
    points = np.random.default_rng(seed).uniform(box[0], box[1], (samples, len(box[0])))
    for d in denominators:
        v = values(d, points)
        scale = np.nanmax(np.abs(v), initial=0.0)
        if not np.isfinite(v).all() or (v.min() < 0 < v.max()) or np.abs(v).min() <= 1e-6 * scale:
            return True
    return False


def compact(expr: Expression, rows: np.ndarray, scale: float) -> Expression:
    """``expr`` in sympy's canonical form (:func:`~mbrl_symbolic.algebra.simplified`) without
    the terms of its top-level sum that stay below ``1e-6 * scale`` on ``rows`` (N, D), e.g. the
    intercepts of 1e-10 that a search in float32 leaves in ``x' = x + 0.02 x_dot``; ``scale`` is
    the target's standard deviation. The canonical form is kept only where it equals ``expr`` on
    ``rows`` to float64 round-off (sympy's rewrites hold over the complex numbers, so outside an
    operator's real domain they may differ)."""
    candidate = simplified(expr)
    if candidate is not expr and not _same_values(expr, candidate, rows):
        return expr
    try:
        parts = terms(candidate)
        kept = [p for p in parts if np.nanmax(np.abs(values(p, rows)), initial=0.0) > 1e-6 * scale]
        return total(kept, expr.n_inputs) if len(kept) < len(parts) else candidate
    except ExpressionError:  # a term sympy writes with a function that has no node form
        return candidate


def values(expr: Expression, rows: np.ndarray) -> np.ndarray:
    """``expr`` on the rows ``rows`` (M, D), in double precision: (M,)."""
    with torch.no_grad():
        return compile_expression(expr, 0)(torch.as_tensor(rows, dtype=torch.float64),
                                            torch.tensor(expr.constants, dtype=torch.float64)).numpy()


def squared_errors(candidates: Sequence[FrontEntry], rows: Rows) -> np.ndarray:
    """Each candidate's squared error on each of ``rows`` (x (N, D), t (N,)): (candidates, N), with
    inf where a prediction is not finite, so that such a candidate is never the best."""
    errors = np.stack([(values(e.expression, rows[0]) - rows[1]) ** 2 for e in candidates])
    return np.where(np.isfinite(errors), errors, np.inf)


def _same_values(a: Expression, b: Expression, rows: np.ndarray) -> bool:
    before, after = values(a, rows), values(b, rows)
    finite = np.isfinite(before)
    return bool(np.array_equal(finite, np.isfinite(after)) and np.allclose(
        after[finite], before[finite], rtol=1e-9, atol=1e-12 * (1 + np.abs(before[finite]).max(initial=0))))
