"""A law's constants fitted to rows: the robust (Huber) refit that every chosen law gets, the removal
of constants its rows cannot tell from zero, and the rows a smooth law leaves undescribed."""
import numpy as np
import scipy.optimize
import torch

from mbrl_symbolic.evaluation import compile_expression
from mbrl_symbolic.expression import Expression

from .candidates import compact, huber_scale, values
from .domain import fault, region


# Rows a law does not describe: those beyond Huber's threshold hold at least this share of its
# squared residual (under Gaussian noise, 3 %; a law off on 2 % of rows, InvertedPendulum's at its
# rail, 97-100 %), and that residual is at least this fraction of the target's variance (below it
# the law serves the planner as it is).
KINK_SHARE, KINK_NMSE = 0.5, 1e-3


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


def refit_constants(expr: Expression, x: np.ndarray, t: np.ndarray, max_evaluations: int = 50) -> Expression:
    """``expr`` with its constants refitted to ``t`` (N,) on ``x`` (N, D), or ``expr`` itself when
    that does not lower the loss or leaves a non-finite prediction. The loss is Huber's (scipy's
    trust-region reflective least squares from the current values, at most ``max_evaluations``
    evaluations of the residuals): squared
    for residuals up to ``HUBER_SCALE`` robust standard deviations of ``expr``'s own residuals
    (1.4826 x their median absolute value, at least ``HUBER_FLOOR`` of the target's), linear beyond.
    A few rows that the law cannot describe, such as a joint limit's or a contact's, then no longer
    pull its constants away from the rows it does describe (under squares, InvertedPendulum's 3-7 %
    of rows at its rail made a linear velocity law's error on the others 90-22,000x larger:
    docs/notes/results_log.md section 24); where every residual is within the scale, the fit is least squares.
    Refitted constants that leave the law undefined somewhere around the rows (:mod:`.domain`)
    are not taken."""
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
        fit = scipy.optimize.least_squares(residual, start, jac=jacobian, method="trf", max_nfev=max_evaluations,
                                           loss="huber",
                                           f_scale=scale)
    except (ValueError, np.linalg.LinAlgError):
        return expr
    after = residual(fit.x)
    if not np.isfinite(after).all() or loss(after) >= loss(before):
        return expr
    refitted = expr.with_constants(fit.x.tolist())
    # Constants that move a pole (or a log's zero) into the region around the rows are not taken.
    if fault(refitted, region(x)) and not fault(expr, region(x)):
        return expr
    return refitted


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
