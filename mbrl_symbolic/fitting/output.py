"""One output's fit: the user's known law, last round's law where it still holds, or a search
(standardise, search, fold back into the raw inputs, put in compact canonical form, choose among
the candidates); and its noise model.

Everything here is a plain function of plain data, so a fit backend can run it in any process.
"""
import logging
import math
import time
from dataclasses import dataclass, replace
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from mbrl_symbolic.algebra import size
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.front import FrontEntry
from mbrl_symbolic.regressors import build, fitted_expression

from .candidates import choose, compact, mse, values
from .domain import Region, fault, region, saturated_quotients
from .constants import refit_constants, without_negligible_constants
from .noise_model import fit_noise
from .rows import Rows, subsample
from .settings import FitSettings

log = logging.getLogger(__name__)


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
    """Fits output ``output``'s target ``t`` (N,) over inputs ``x`` (N, D), both finite, with
    optional held-out rows ``(x_val (M, D), t_val (M,))``, unseen rows among ``x``'s: the user's
    known expression if there is one (constants refitted if ``settings.refit_known``), else the
    previous round's ``(expression, held-out error)`` if :func:`reuse` keeps it, else one search
    (:func:`search`) with the regressor's ``allowed_symbols``, or ``symbols`` where given.

    With rows ``beyond`` the ones of ``x`` (the shell of :func:`~mbrl_symbolic.fitting.rows.shell_split`),
    those take the held-out rows' part in the search, the reuse and the choice, and ``held_out``
    gives ``inside``; the round refits the chosen law's constants on all the member's rows once
    every member has chosen, so that no candidate has seen the shell when the members choose."""
    if beyond is not None:
        fit = fit_output(x, t, settings, random_state, max_time, beyond, previous, output, symbols=symbols)
        fit.inside, fit.beyond = mse(fit.expression, held_out), fit.error
        return fit
    begin = time.perf_counter()
    known = settings.known[output] if output < len(settings.known) else None
    if known is not None:
        expr = refit_constants(known, x, t) if settings.refit_known else known
        fit = OutputFit(expr, [FrontEntry(expr, size(expr), mse(expr, held_out))], mse(expr, held_out))
    elif previous is not None and settings.reuse.tolerance is not None and held_out is not None and \
            (kept := reuse(previous[0], previous[1], x, t, held_out, settings.reuse.tolerance)) is not None:
        fit = kept
    else:
        fit = search(x, t, settings, random_state, max_time, held_out, output, symbols)
    fit.seconds = time.perf_counter() - begin
    fit.inside = fit.error
    return fit


def search(x: np.ndarray, t: np.ndarray, settings: FitSettings, random_state: int, max_time: Optional[int],
           held_out: Optional[Rows], output: int = 0, symbols: Optional[str] = None) -> OutputFit:
    """One search of ``t`` (N,) over ``x`` (N, D) on at most ``budget.search_rows`` of them,
    standardised; its candidates (``front_``) in raw inputs and compact canonical form (with
    ``settings.refit_candidates`` and held-out rows, constants refitted and scored again), the
    user's seed expressions for this output among them, one chosen by ``selection.rule`` on the
    sizes a reader sees, passing over candidates that are not defined around the rows
    (:mod:`.domain`); constants refitted on all rows where the search saw a sample."""
    t_mean, t_std = float(t.mean()), float(t.std())
    if len(t) < 2 or t_std <= 1e-12 * max(1.0, abs(t_mean)):
        constant = Expression.constant(t_mean, x.shape[1])
        return OutputFit(constant, [FrontEntry(constant, 1)], mse(constant, held_out))
    rng = np.random.default_rng(random_state)
    x_s, t_s = subsample(x, t, settings.budget.search_rows, rng)
    val = None if held_out is None or not len(held_out[1]) else subsample(*held_out, settings.budget.search_rows, rng)
    check = x_s if val is None else np.concatenate([x_s, val[0]])
    estimator, raw, bound = _run_search(x_s, t_s, val, settings, random_state, max_time, symbols, check)
    front = [FrontEntry(raw(e.expression), 0, e.error * t_std**2, e.se * t_std**2, e.criteria)
             for e in getattr(estimator, "front_", [])]
    if settings.refit_candidates and val is not None:
        # Operon's few local-search steps per evaluation leave constants short of their optimum,
        # and the chosen law's constants are refitted anyway: each candidate is judged refitted,
        # without the constants its rows cannot tell from zero (here, so that the members that
        # choose it share its form). In full: after 12 steps the toy's exact reward law, whose
        # frequency converges last, lost to a stand-in in seed 1 (0.61 of optimal, against 1.00).
        where = region(check)
        front = [FrontEntry.scored(refitted, 0, (values(refitted, val[0]) - val[1]) ** 2, e.criteria)
                 for e in front for refitted in [refit_law(e.expression, x_s, t_s, where)]]
    seeds = settings.seeds[output] if output < len(settings.seeds) else ()
    if seeds and not front:  # a regressor without candidates: its own result is one
        front = [FrontEntry(raw(fitted_expression(estimator)), 0)]
    front += [FrontEntry(refit_constants(seed_expression, x_s, t_s), 0) for seed_expression in seeds]
    if seeds and val is not None:  # score them all alike on the held-out rows
        front = [FrontEntry.scored(e.expression, 0, (values(e.expression, val[0]) - val[1]) ** 2, e.criteria)
                 if math.isnan(e.error) else e for e in front]
    if front:
        for entry in front:
            entry.size = size(entry.expression)
        front.sort(key=lambda e: (e.size, e.error))
        chosen = choose(front, settings.rule, check, val)
        if chosen is None:  # no candidate is defined around the rows: the mean is
            log.warning("no candidate of %d is finite and defined around the rows: the law is the target's mean",
                        len(front))
            chosen = FrontEntry(Expression.constant(t_mean, x.shape[1]), 1)
            front.append(chosen)
        expr = chosen.expression
    else:
        expr = raw(fitted_expression(estimator))
        front = [FrontEntry(expr, size(expr))]
    if len(t_s) < len(t):  # the search saw a sample: its constants come from all rows
        refitted = refit_constants(expr, x, t)
        front, expr = with_refit(front, expr, refitted), refitted
    return OutputFit(expr, front, mse(expr, held_out), bound)


def _run_search(x: np.ndarray, t: np.ndarray, val: Optional[Rows], settings: FitSettings, random_state: int,
                max_time: Optional[int], symbols: Optional[str], check: np.ndarray):
    """The fitted regressor on standardised rows, the map of its expressions back to raw inputs
    and targets in compact form, and whether the time limit stopped it."""
    t_mean, t_std = float(t.mean()), float(t.std())
    x_mean, x_std = x.mean(axis=0), x.std(axis=0)
    x_std = np.where(x_std > 1e-12, x_std, 1.0)
    overrides: Dict[str, Any] = {"random_state": random_state}
    if symbols is not None:
        overrides["allowed_symbols"] = symbols
    if "n_threads" in settings.regressor and settings.regressor.n_threads is None:
        overrides["n_threads"] = settings.threads
    own_limit = settings.regressor.get("max_time")
    if max_time is not None and (own_limit is None or max_time < own_limit):
        overrides["max_time"] = max_time
    estimator = build(settings.regressor, **overrides)
    eval_set = None if val is None else ((val[0] - x_mean) / x_std, (val[1] - t_mean) / t_std)
    start = time.perf_counter()
    estimator.fit((x - x_mean) / x_std, (t - t_mean) / t_std, eval_set=eval_set)
    # A regressor that stops between pieces of its search says so; others ran out their clock.
    bound = "max_time" in overrides and bool(getattr(estimator, "stats_", {}).get(
        "time_bound", time.perf_counter() - start >= overrides["max_time"]))
    log.debug("fit on %d rows (%d held out): %s", len(x), 0 if val is None else len(val[1]),
              getattr(estimator, "stats_", None))
    standardise = [
        Expression((("mul",), ("const", 1.0 / s), ("sub",), ("var", j), ("const", float(mu))), x.shape[1])
        for j, (mu, s) in enumerate(zip(x_mean, x_std))
    ]

    where = region(check)

    def raw(expr: Expression) -> Expression:
        law = compact(expr.substitute_inputs(standardise).affine(t_std, t_mean), check, t_std)
        return with_divisions(law, x, t, where)

    return estimator, raw, bound


def with_divisions(law: Expression, x: np.ndarray, t: np.ndarray, where: Region) -> Expression:
    """``law`` with the analytic quotients that stand in for divisions in the region ``where``
    written as those divisions (:func:`~mbrl_symbolic.fitting.domain.saturated_quotients`), in
    compact form, constants refitted on ``t`` (N,) over ``x`` (N, D) and those the rows cannot
    tell from zero dropped, where that fits the rows as well (a mean squared error at most 0.1 %
    above ``law``'s, plus ``1e-12`` of the target's variance); else ``law``. So ``x / (K + x)``
    prints as the textbook writes it, and an ``aq`` that its rows tell from a division stays."""
    divided = saturated_quotients(law, where)
    if divided is law:
        return law
    t_std = float(np.std(t))
    divided = without_negligible_constants(refit_constants(compact(divided, x, t_std), x, t), x, t)
    with np.errstate(all="ignore"):
        before, after = mse(law, (x, t)), mse(divided, (x, t))
    return divided if after <= (1 + 1e-3) * before + 1e-12 * t_std**2 else law


def refit_law(expr: Expression, x: np.ndarray, t: np.ndarray, where: Optional[Region] = None) -> Expression:
    """``expr`` with its constants refitted to ``t`` (N,) on ``x`` (N, D), those the rows cannot
    tell from zero dropped, and its saturated quotients written as divisions (:func:`with_divisions`,
    over ``where``, by default the rows' region). The rewrite comes after the refit because a
    refit can carry a divisor past saturation: chemostat's ``aq(a, -32.4 x0 - 32.4)`` came out
    of a candidate whose divisor the search had left below it."""
    law = without_negligible_constants(refit_constants(expr, x, t), x, t)
    return with_divisions(law, x, t, region(x) if where is None else where)


def with_refit(front: List[FrontEntry], chosen: Expression, refitted: Expression) -> List[FrontEntry]:
    """``front`` with the chosen candidate shown with its refitted constants (its held-out scores
    are the ones it was chosen by), so that the law a reader sees is among its candidates."""
    return [replace(e, expression=refitted) if e.expression == chosen else e for e in front]


def reuse(expr: Expression, error: float, x: np.ndarray, t: np.ndarray, held_out: Rows,
          tolerance: float) -> Optional[OutputFit]:
    """The previous round's ``expr``, constants refitted on ``x``, ``t``, if its error on the new
    held-out rows is at most ``(1 + tolerance)`` times ``error`` plus ``1e-12`` of the target's
    variance (an exact law's round-off); else None. ``error`` is the law's held-out error in the
    round it was searched, carried by every round that keeps it (``OutputFit.reference``): measured
    against last round's error instead, a law could drift by ``(1 + tolerance)`` every round and be
    kept for ever while each round's data move past it."""
    if not len(held_out[1]) or not math.isfinite(error):
        return None
    refitted = refit_constants(expr, x, t)
    if fault(refitted, region(np.concatenate([x, held_out[0]]))):  # the new rows reach its pole: search anew
        return None
    new_error = mse(refitted, held_out)
    if new_error <= (1 + tolerance) * error + 1e-12 * float(np.var(t)):
        return OutputFit(refitted, [FrontEntry(refitted, size(refitted), new_error)], new_error, reused=True,
                         reference=error)
    return None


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
    noise_settings = replace(settings, regressor=settings.noise_regressor(), known=(), seeds=())

    def fit(xa: np.ndarray, za: np.ndarray, val: Rows) -> Expression:
        return search(xa, za, noise_settings, random_state, max_time, val).expression

    floor = 1e-12 * max(float(np.var(own[1])), 1e-300)
    return fit_noise(settings.noise_model, rows[0][finite], residuals[finite], fit, values, floor)
