"""One training round as a plain function: each member's rows in, ``[member][output]`` expressions out.

A round runs one regression per (member, output) on standardised inputs and targets and folds the
standardisation back, so the expressions are functions of the raw model inputs. Fits are seeded
from ``(seed, member, output, round_index)``; rows with NaN or inf are dropped and counted; an
optional time limit bounds the whole round.
"""
import logging
import math
import time
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import omegaconf

from mbrl_symbolic.expression import Expression
from mbrl_symbolic.regressors import build, fitted_expression

log = logging.getLogger(__name__)

Rows = Tuple[np.ndarray, np.ndarray]


@dataclass
class RoundResult:
    """What a training round produced.

    Attributes:
        members: ``members[m][o]``, the expression of output ``o`` of member ``m``.
        target_low, target_high, target_mean: per output (shape (out,)), over every member's
            finite rows.
        rows: finite training rows per member.
        dropped_rows: rows with NaN or inf, all members together.
        time_bound_fits: fits that the round's time limit stopped.
        wall_s: the round's wall-clock seconds.
    """

    members: List[List[Expression]]
    target_low: np.ndarray
    target_high: np.ndarray
    target_mean: np.ndarray
    rows: List[int]
    dropped_rows: int
    time_bound_fits: int
    wall_s: float


def canonical_rows(x: np.ndarray, y: np.ndarray) -> Rows:
    """A member's bootstrap multiset in sorted order, with repetitions of whole epochs divided out,
    so that the rows a round fits on do not depend on batch size or epoch count."""
    rows, counts = np.unique(np.concatenate([x, y], axis=1), axis=0, return_counts=True)
    counts = counts // np.gcd.reduce(counts)
    rows = np.repeat(rows, counts, axis=0)
    return rows[:, : x.shape[1]], rows[:, x.shape[1]:]


def fit_output(x: np.ndarray, t: np.ndarray, regressor: omegaconf.DictConfig, random_state: int,
               max_time: Optional[int] = None) -> Tuple[Expression, bool]:
    """One search for target ``t`` (N,) over inputs ``x`` (N, D), both finite. Returns the expression
    in the raw inputs and whether ``max_time`` stopped the search."""
    n_inputs = x.shape[1]
    t_mean, t_std = float(t.mean()), float(t.std())
    if len(t) < 2 or t_std <= 1e-12 * max(1.0, abs(t_mean)):
        return Expression.constant(t_mean, n_inputs), False
    x_mean, x_std = x.mean(axis=0), x.std(axis=0)
    x_std = np.where(x_std > 1e-12, x_std, 1.0)
    overrides: Dict[str, Any] = {"random_state": random_state}
    own_limit = regressor.get("max_time")
    if max_time is not None and (own_limit is None or max_time < own_limit):
        overrides["max_time"] = max_time
    estimator = build(regressor, **overrides)
    start = time.perf_counter()
    estimator.fit((x - x_mean) / x_std, (t - t_mean) / t_std)
    bound = "max_time" in overrides and time.perf_counter() - start >= overrides["max_time"]
    standardise = [
        Expression((("mul",), ("const", 1.0 / s), ("sub",), ("var", j), ("const", float(mu))), n_inputs)
        for j, (mu, s) in enumerate(zip(x_mean, x_std))
    ]
    return fitted_expression(estimator).substitute_inputs(standardise).affine(t_std, t_mean), bound


def fit_seed(seed: int, member: int, output: int, round_index: int) -> int:
    return int(np.random.SeedSequence([seed, member, output, round_index]).generate_state(1)[0])


def fit_round(data: Sequence[Rows], regressor: omegaconf.DictConfig, *, seed: int, round_index: int,
              time_limit: Optional[float] = None) -> RoundResult:
    """Fits every output of every member on that member's rows.

    Args:
        data: per member, inputs (N_m, D) and targets (N_m, out); rows may hold NaN or inf.
        regressor: the regressor's Hydra node (see :mod:`mbrl_symbolic.regressors`).
        seed, round_index: fit ``k`` = (member, output) of round ``round_index`` is seeded from
            ``(seed, member, output, round_index)``.
        time_limit: wall-clock seconds for the whole round, or None. Each fit's ``max_time`` is
            what is left of it shared among the fits left (whole seconds, never above the
            regressor's own ``max_time``).

    Raises:
        ValueError: when a member has no finite row.
    """
    start = time.perf_counter()
    deadline = None if time_limit is None else start + time_limit
    n_members, n_outputs = len(data), data[0][1].shape[1]
    members, finite_rows, dropped, time_bound = [], [], 0, 0
    for m, (x, y) in enumerate(data):
        finite = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1)
        dropped += int((~finite).sum())
        x, y = x[finite], y[finite]
        if len(x) == 0:
            raise ValueError(f"member {m} has no finite training transition: every row holds NaN or inf; "
                             "check the environment's observations and rewards.")
        finite_rows.append(y)
        outputs = []
        for o in range(n_outputs):
            max_time = None
            if deadline is not None:
                fits_left = (n_members - m) * n_outputs - o
                max_time = max(0, math.floor((deadline - time.perf_counter()) / fits_left))
            expr, bound = fit_output(x, y[:, o], regressor, fit_seed(seed, m, o, round_index), max_time)
            outputs.append(expr)
            time_bound += bound
        members.append(outputs)
    all_y = np.concatenate(finite_rows)
    wall = time.perf_counter() - start
    if dropped:
        log.warning("dropped %d training rows with NaN or inf (all members together)", dropped)
    if time_bound:
        log.warning("%d of %d fits stopped at their share of the %g s round time limit; their results depend on "
                    "this machine's speed", time_bound, n_members * n_outputs, time_limit)
    log.info("symbolic fit %d: %d members x %d outputs on %s rows in %.1f s", round_index + 1, n_members, n_outputs,
             "/".join(str(len(y)) for y in finite_rows), wall)
    return RoundResult(members=members, target_low=all_y.min(axis=0), target_high=all_y.max(axis=0),
                       target_mean=all_y.mean(axis=0), rows=[len(y) for y in finite_rows],
                       dropped_rows=dropped, time_bound_fits=time_bound, wall_s=wall)
