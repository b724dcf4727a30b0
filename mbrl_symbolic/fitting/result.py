"""What a training round produced (:class:`RoundResult`), and the round's summary in the log."""
import logging
import warnings
from dataclasses import dataclass
from typing import Callable, List, Optional, Protocol, Sequence

import numpy as np

from mbrl_symbolic.algebra import size
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.front import FrontEntry
from mbrl_symbolic.regressors import symbol_list

from .constants import undescribed_fraction
from .output import OutputFit
from .rows import Rows
from .settings import FitSettings

log = logging.getLogger("mbrl_symbolic.fitting.round")


class Correction(Protocol):
    """What a model adds to its laws (its learned residuals, :mod:`mbrl_symbolic.residuals`)."""

    def values(self, m: int, x: np.ndarray) -> np.ndarray:
        """Member ``m``'s addition on raw inputs ``x`` (N, D): (N, out)."""


@dataclass
class RoundResult:
    """What a training round produced.

    Attributes:
        members: ``members[m][o]``, the expression of output ``o`` of member ``m``.
        fronts: ``fronts[m][o]``, the candidates that expression was chosen from, smallest first:
            each a :class:`FrontEntry` over the raw inputs, held-out errors in the target's units.
        errors: ``errors[m][o]``, the expression's held-out mean squared error in the round it was
            searched (a law kept by reuse carries it on; NaN: unknown): what the next round's reuse
            compares against.
        reused: ``reused[m][o]``, whether the previous round's expression was kept.
        fit_seconds: ``fit_seconds[m][o]``, each fit's wall-clock seconds.
        logvars: ``logvars[m][o]``, the noise model's log-variance expression (empty for a
            deterministic model).
        inside, beyond: ``[m][o]``, the chosen law's mean squared error on unseen rows among the
            fitted ones (out of bag) and on the rows beyond them (the shell; NaN unless
            ``holdout`` is ``shell``), before its constants saw the shell; a reward over the next
            observation's, on the next observation the member's laws predict.
        reward_laws: where the reward is searched over the next observation, per member, the reward law over
            ``[inputs, next observation]`` (inputs (D + obs)) that ``members[m][-1]`` composes with
            the member's dynamics laws; empty otherwise.
        target_low, target_high, target_mean: per output (shape (out,)), over every member's
            finite rows.
        rows: finite training rows per member.
        dropped_rows: rows with NaN or inf, all members together.
        time_bound_fits: fits that the round's time limit stopped.
        wall_s: the round's wall-clock seconds, less the correction's.
        correction: what the round's ``correct`` fitted on the final laws (None without one).
    """

    members: List[List[Expression]]
    fronts: List[List[List[FrontEntry]]]
    errors: List[List[float]]
    reused: List[List[bool]]
    fit_seconds: List[List[float]]
    logvars: List[List[Expression]]
    inside: List[List[float]]
    beyond: List[List[float]]
    target_low: np.ndarray
    target_high: np.ndarray
    target_mean: np.ndarray
    rows: List[int]
    dropped_rows: int
    time_bound_fits: int
    wall_s: float
    reward_laws: List[Expression]
    correction: Optional[Correction] = None


def warn_time_bound(time_bound: int, searches: int, time_limit: Optional[float], round_index: int) -> None:
    """Warns (``RuntimeWarning`` and the log) when the round's safety net stopped ``time_bound`` searches."""
    if time_bound:
        message = (f"{time_bound} of {searches} searches of symbolic fit {round_index + 1} stopped at the "
                   f"{time_limit:g} s safety net of dynamics_model.budget.fit_time_limit: their laws depend on this "
                   "machine's speed, not on the seed and the data alone; raise the limit or lower the search budget")
        warnings.warn(message, RuntimeWarning, stacklevel=3)
        log.warning("%s", message)


def log_round(fits: List[List[OutputFit]], rows: Sequence[Rows], finite: Sequence[Rows],
              cut: Callable[[np.ndarray, int], np.ndarray], names: Sequence[str], settings: FitSettings,
              out_of_bag: Sequence[Rows], inside: Sequence[Rows], shell: Optional[Rows],
              reward_laws: List[Expression], dropped: int, time_bound: int, wall: float, round_index: int) -> RoundResult:
    """The round's :class:`RoundResult`, its summary logged: rows, sizes, kept laws, the laws that
    leave rows undescribed and the held-out errors inside and beyond the fitted rows."""
    members, outputs = len(fits), len(names)
    own = set(symbol_list(settings.regressor.get("allowed_symbols")))
    searched = own.union(*(symbol_list(s) for s in settings.operator_sets() if s))
    hinges = None if {"fmin", "fmax"} & searched else ",".join(
        symbol_list(settings.selection.alternative_symbols) + ["fmin", "fmax"])
    _log_undescribed(fits, rows, cut, names, hinges)
    all_y = np.concatenate([y for _, y in finite])
    if dropped:
        log.warning("dropped %d training rows with NaN or inf (all members together)", dropped)
    sizes = [int(np.median([size(fits[m][o].expression) for m in range(members)])) for o in range(outputs)]
    kept = [sum(fits[m][o].reused for m in range(members)) for o in range(outputs)]
    log.info("symbolic fit %d: %d members x %d outputs on %s rows (%s out of bag%s) in %.1f s; nodes per output "
             "(median over members): %s; kept from the last round (of %d members): %s", round_index + 1, members, outputs,
             "/".join(str(len(y)) for _, y in finite), "/".join(str(len(y)) for _, y in out_of_bag),
             "" if shell is None else f", {len(shell[1])} in the held-out shell", wall, dict(zip(names, sizes)),
             members, dict(zip(names, kept)))
    if settings.operator_sets():
        extra = searched - own
        uses = [sum(any(n[0] in extra for n in fits[m][o].expression.nodes) for m in range(members))
                for o in range(outputs)]
        log.info("laws with %s (of %d members): %s", ",".join(sorted(extra)), members, dict(zip(names, uses)))
    variance = np.maximum(all_y.var(axis=0), 1e-300)
    within = [np.median([f[o].inside for f in fits]) / variance[o] for o in range(outputs)]
    if shell is None:
        log.info("held-out NMSE on out-of-bag rows (median over members; the rows beyond the fit are not held "
                 "out): %s", ", ".join(f"{names[o]} {within[o]:.2g}" for o in range(outputs)))
    else:
        log.info("held-out NMSE inside / beyond the fitted rows (median over members): %s", ", ".join(
            f"{names[o]} {within[o]:.2g} / {np.median([f[o].beyond for f in fits]) / variance[o]:.2g}"
            for o in range(outputs)))
    return RoundResult(members=[[f.expression for f in row] for row in fits],
                       fronts=[[f.front for f in row] for row in fits],
                       errors=[[f.reference if f.reused else f.error for f in row] for row in fits],
                       reused=[[f.reused for f in row] for row in fits],
                       fit_seconds=[[f.seconds for f in row] for row in fits],
                       logvars=[[f.logvar for f in row] for row in fits] if settings.noise_model else [],
                       reward_laws=reward_laws,
                       inside=[[f.inside for f in row] for row in fits],
                       beyond=[[f.beyond for f in row] for row in fits],
                       target_low=all_y.min(axis=0), target_high=all_y.max(axis=0), target_mean=all_y.mean(axis=0),
                       rows=[len(y) for _, y in finite], dropped_rows=dropped, time_bound_fits=time_bound,
                       wall_s=wall)


def _log_undescribed(fits: List[List[OutputFit]], rows_data: Sequence[Rows],
                     cut: Callable[[np.ndarray, int], np.ndarray], names: Sequence[str], hinges: Optional[str]) -> None:
    """Names the outputs whose laws leave rows they do not describe
    (:func:`~mbrl_symbolic.fitting.output.undescribed_fraction`): a kink that no law has, such as a
    joint limit or a contact, which ``selection.alternative_symbols`` lets the searches write down
    when the rows are among the ones they see (docs/notes/results_log.md sections 25 and 26). Where the
    hinges are already searched (``hinges`` None) the line says so; otherwise it suggests ``hinges``, the
    current alternative symbols with the hinges added, so that following it keeps the other operators."""
    found = []
    for o, name in enumerate(names):
        fractions = [undescribed_fraction(row[o].expression, cut(x, o), y[:, o])
                     for row, (x, y) in zip(fits, rows_data)]
        if any(fractions):
            found.append(f"{name} in {sum(f > 0 for f in fractions)} of {len(fits)} members "
                         f"({100 * max(fractions):.1f} % of rows)")
    if found:
        hint = ("fmin,fmax are searched and found none that holds" if hinges is None
                else f"selection.alternative_symbols={hinges} searches for one")
        log.info("laws that leave rows they do not describe (a kink they lack, e.g. a joint limit or a contact; "
                 "%s): %s", hint, "; ".join(found))
