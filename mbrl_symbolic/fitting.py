"""One training round as a plain function: each member's rows in, ``[member][output]`` expressions out.

A round runs one regression per (member, output) on standardised inputs and targets, with the
member's out-of-bag rows (rows other members drew and this one did not) as held-out rows for the
regressor's early stopping and model selection. The standardisation is folded back and the result
put in sympy's canonical form, so the stored expressions are compact functions of the raw model
inputs. Fits are seeded from ``(seed, member, output, round_index)``; rows with NaN or inf are
dropped and counted; an optional time limit bounds the whole round.
"""
import logging
import math
import time
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import omegaconf
import torch

from mbrl_symbolic.equations import simplified, size, terms, total
from mbrl_symbolic.evaluation import compile_expression
from mbrl_symbolic.expression import Expression, ExpressionError
from mbrl_symbolic.regressors import FrontEntry, build, fitted_expression, select_from_front

log = logging.getLogger(__name__)

Rows = Tuple[np.ndarray, np.ndarray]


@dataclass
class RoundResult:
    """What a training round produced.

    Attributes:
        members: ``members[m][o]``, the expression of output ``o`` of member ``m``.
        fronts: ``fronts[m][o]``, the candidates that expression was chosen from, smallest first:
            each a :class:`FrontEntry` over the raw inputs, held-out errors in the target's units.
        target_low, target_high, target_mean: per output (shape (out,)), over every member's
            finite rows.
        rows: finite training rows per member.
        dropped_rows: rows with NaN or inf, all members together.
        time_bound_fits: fits that the round's time limit stopped.
        wall_s: the round's wall-clock seconds.
    """

    members: List[List[Expression]]
    fronts: List[List[List[FrontEntry]]]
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


def out_of_bag(data: Sequence[Rows]) -> List[Rows]:
    """Per member, the rows of the other members' samples that its own sample lacks."""
    rows = [np.ascontiguousarray(np.concatenate([x, y], axis=1)) for x, y in data]
    union = np.unique(np.concatenate(rows), axis=0)
    width = data[0][0].shape[1]
    out = []
    for own in rows:
        seen = {r.tobytes() for r in own}
        extra = union[[r.tobytes() not in seen for r in union]]
        out.append((extra[:, :width], extra[:, width:]))
    return out


def fit_output(x: np.ndarray, t: np.ndarray, regressor: omegaconf.DictConfig, random_state: int,
               max_time: Optional[int] = None, held_out: Optional[Rows] = None, selection: str = "one_se",
               pole_margin: Optional[float] = None) -> Tuple[Expression, List[FrontEntry], bool]:
    """One search for target ``t`` (N,) over inputs ``x`` (N, D), both finite, with optional
    held-out rows ``(x_val (M, D), t_val (M,))``. When the regressor returns candidates
    (``front_``), each is put in raw inputs and canonical form and one is chosen by ``selection``
    (see :func:`~mbrl_symbolic.regressors.select_from_front`), on the sizes a reader sees; with a
    ``pole_margin``, candidates with a pole in the data's box widened by that fraction of its
    width on each side (:func:`has_pole`) are passed over while another remains. Returns the
    expression in the raw inputs, the candidates (raw inputs, held-out errors in the
    target's units) and whether ``max_time`` stopped the search."""
    n_inputs = x.shape[1]
    t_mean, t_std = float(t.mean()), float(t.std())
    if len(t) < 2 or t_std <= 1e-12 * max(1.0, abs(t_mean)):
        constant = Expression.constant(t_mean, n_inputs)
        return constant, [FrontEntry(constant, 1)], False
    x_mean, x_std = x.mean(axis=0), x.std(axis=0)
    x_std = np.where(x_std > 1e-12, x_std, 1.0)
    overrides: Dict[str, Any] = {"random_state": random_state}
    own_limit = regressor.get("max_time")
    if max_time is not None and (own_limit is None or max_time < own_limit):
        overrides["max_time"] = max_time
    estimator = build(regressor, **overrides)
    eval_set = None
    if held_out is not None and len(held_out[1]):
        eval_set = ((held_out[0] - x_mean) / x_std, (held_out[1] - t_mean) / t_std)
    start = time.perf_counter()
    estimator.fit((x - x_mean) / x_std, (t - t_mean) / t_std, eval_set=eval_set)
    bound = "max_time" in overrides and time.perf_counter() - start >= overrides["max_time"]
    log.debug("fit on %d rows (%d held out): %s", len(x), 0 if eval_set is None else len(eval_set[1]),
              getattr(estimator, "stats_", None))
    standardise = [
        Expression((("mul",), ("const", 1.0 / s), ("sub",), ("var", j), ("const", float(mu))), n_inputs)
        for j, (mu, s) in enumerate(zip(x_mean, x_std))
    ]
    check = x if held_out is None else np.concatenate([x, held_out[0]])

    def raw(expr: Expression) -> Expression:
        return compact(expr.substitute_inputs(standardise).affine(t_std, t_mean), check, t_std)

    front = [FrontEntry(raw(e.expression), 0, e.error * t_std**2, e.se * t_std**2, e.criteria)
             for e in getattr(estimator, "front_", [])]
    if not front:
        expr = raw(fitted_expression(estimator))
        return expr, [FrontEntry(expr, size(expr))], bound
    for entry in front:
        entry.size = size(entry.expression)
    front.sort(key=lambda e: (e.size, e.error))
    candidates = front
    if pole_margin is not None:
        low, high = check.min(axis=0), check.max(axis=0)
        box = (low - pole_margin * (high - low), high + pole_margin * (high - low))
        candidates = [e for e in front if not has_pole(e.expression, box, random_state)] or front
    return candidates[select_from_front(candidates, selection)].expression, front, bound


def has_pole(expr: Expression, box: Tuple[np.ndarray, np.ndarray], seed: int, samples: int = 4096) -> bool:
    """Whether a divisor of ``expr`` changes sign or comes within 1e-6 of its own scale of zero
    at ``samples`` uniform points of ``box`` (low (D,), high (D,)): a pole where the planner may
    sample."""
    denominators = expr.denominators()
    if not denominators:
        return False
    points = np.random.default_rng(seed).uniform(box[0], box[1], (samples, len(box[0])))
    for d in denominators:
        v = _values(d, points)
        scale = np.nanmax(np.abs(v), initial=0.0)
        if not np.isfinite(v).all() or (v.min() < 0 < v.max()) or np.abs(v).min() <= 1e-6 * scale:
            return True
    return False


def compact(expr: Expression, rows: np.ndarray, scale: float) -> Expression:
    """``expr`` in sympy's canonical form (:func:`~mbrl_symbolic.equations.simplified`) without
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
        kept = [p for p in parts if np.nanmax(np.abs(_values(p, rows)), initial=0.0) > 1e-6 * scale]
        return total(kept, expr.n_inputs) if len(kept) < len(parts) else candidate
    except ExpressionError:  # a term sympy writes with a function that has no node form
        return candidate


def _values(expr: Expression, rows: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return compile_expression(expr, 0)(torch.as_tensor(rows, dtype=torch.float64),
                                            torch.tensor(expr.constants, dtype=torch.float64)).numpy()


def _same_values(a: Expression, b: Expression, rows: np.ndarray) -> bool:
    before, after = _values(a, rows), _values(b, rows)
    finite = np.isfinite(before)
    return bool(np.array_equal(finite, np.isfinite(after)) and np.allclose(
        after[finite], before[finite], rtol=1e-9, atol=1e-12 * (1 + np.abs(before[finite]).max(initial=0))))


def fit_seed(seed: int, member: int, output: int, round_index: int) -> int:
    return int(np.random.SeedSequence([seed, member, output, round_index]).generate_state(1)[0])


def fit_round(data: Sequence[Rows], regressor: omegaconf.DictConfig, *, seed: int, round_index: int,
              time_limit: Optional[float] = None, selection: str = "one_se",
              pole_margin: Optional[float] = None) -> RoundResult:
    """Fits every output of every member on that member's rows.

    Args:
        data: per member, inputs (N_m, D) and targets (N_m, out); rows may hold NaN or inf.
        regressor: the regressor's Hydra node (see :mod:`mbrl_symbolic.regressors`).
        seed, round_index: fit ``k`` = (member, output) of round ``round_index`` is seeded from
            ``(seed, member, output, round_index)``.
        time_limit: wall-clock seconds for the whole round, or None. Each fit's ``max_time`` is
            what is left of it shared among the fits left (whole seconds, never above the
            regressor's own ``max_time``).
        selection: how each expression is chosen from its regressor's candidates, on the
            member's out-of-bag rows (see :func:`~mbrl_symbolic.regressors.select_from_front`).
        pole_margin: see :func:`fit_output`; None keeps candidates with poles.

    Raises:
        ValueError: when a member has no finite row.
    """
    start = time.perf_counter()
    deadline = None if time_limit is None else start + time_limit
    n_members, n_outputs = len(data), data[0][1].shape[1]
    finite_data, dropped = [], 0
    for m, (x, y) in enumerate(data):
        finite = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1)
        dropped += int((~finite).sum())
        if not finite.any():
            raise ValueError(f"member {m} has no finite training transition: every row holds NaN or inf; "
                             "check the environment's observations and rewards.")
        finite_data.append((x[finite], y[finite]))
    held_out = out_of_bag(finite_data)
    members, fronts, time_bound = [], [], 0
    for m, ((x, y), (x_val, y_val)) in enumerate(zip(finite_data, held_out)):
        members.append([])
        fronts.append([])
        for o in range(n_outputs):
            max_time = None
            if deadline is not None:
                fits_left = (n_members - m) * n_outputs - o
                max_time = max(0, math.floor((deadline - time.perf_counter()) / fits_left))
            expr, front, bound = fit_output(x, y[:, o], regressor, fit_seed(seed, m, o, round_index), max_time,
                                            (x_val, y_val[:, o]), selection, pole_margin)
            members[-1].append(expr)
            fronts[-1].append(front)
            time_bound += bound
    finite_rows = [y for _, y in finite_data]
    all_y = np.concatenate(finite_rows)
    wall = time.perf_counter() - start
    if dropped:
        log.warning("dropped %d training rows with NaN or inf (all members together)", dropped)
    if time_bound:
        log.warning("%d of %d fits stopped at their share of the %g s round time limit; their results depend on "
                    "this machine's speed", time_bound, n_members * n_outputs, time_limit)
    sizes = [int(np.median([size(members[m][o]) for m in range(n_members)])) for o in range(n_outputs)]
    log.info("symbolic fit %d: %d members x %d outputs on %s rows (%s out of bag) in %.1f s; nodes per output "
             "(median over members): %s", round_index + 1, n_members, n_outputs,
             "/".join(str(len(y)) for y in finite_rows), "/".join(str(len(y)) for _, y in held_out), wall, sizes)
    return RoundResult(members=members, fronts=fronts, target_low=all_y.min(axis=0), target_high=all_y.max(axis=0),
                       target_mean=all_y.mean(axis=0), rows=[len(y) for y in finite_rows],
                       dropped_rows=dropped, time_bound_fits=time_bound, wall_s=wall)
