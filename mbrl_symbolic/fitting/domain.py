"""Where a law is defined: interval bounds of an expression over a region around the data, which
refuse a law whose divisor can vanish, whose ``log``/``sqrt``/``pow`` argument can leave its
domain, or whose ``exp`` argument can grow past :data:`EXP_LIMIT` anywhere in the region.

The region is the box of the rows (each input's [low, high]) widened by :data:`MARGIN` of its
width on each side, with each input kept to the sign it has in all the rows: a concentration
that is positive in every row stays positive (its low end is then widened by the same margin on
a log scale), one that is non-negative stays non-negative. The planner samples states there
before the data reach them, so a law with a pole inside would hand it infinities. Interval
arithmetic bounds each node's values over a box; where the bound of a box cannot rule a fault
out, the box is halved along its widest input, up to :data:`MAX_BOXES` boxes, so a law is refused
only where the fault may really be there (interval bounds overestimate, never underestimate).
Beyond the region nothing is checked: a rollout that leaves it still meets the guard in front of
the planner (:class:`~mbrl_symbolic.evaluation.guard.OutputGuard`), which replaces a non-finite
prediction by the output's fallback and counts it.
"""
import functools
import math
from typing import Tuple

import numpy as np

from mbrl_symbolic.expression import Expression

MARGIN = 0.5
# exp(50) ~ 5e21: finite in the planner's float32 (up to 3.4e38) with room for the constants
# around it.
EXP_LIMIT = 50.0
MAX_BOXES = 256
# aq(a, b) = a / sqrt(1 + b^2) is a / |b| to within 1 / (2 b^2) of it: 0.5 % where |b| >= 10.
SATURATED = 10.0
# Operators that can fault on a finite argument; an expression without them is defined everywhere.
PARTIAL = frozenset({"div", "exp", "log", "logabs", "log1p", "sqrt", "pow", "powabs", "sinh", "cosh", "tan"})

Region = Tuple[np.ndarray, np.ndarray]
Bounds = Tuple[np.ndarray, np.ndarray, np.ndarray]  # low, high, fault: each (boxes,)


def region(rows: np.ndarray, margin: float = MARGIN) -> Region:
    """The region of ``rows`` (N, D): per input, low and high (D,) each; see the module docstring."""
    low, high = np.nanmin(rows, axis=0).astype(np.float64), np.nanmax(rows, axis=0).astype(np.float64)
    width = high - low
    wide_low, wide_high = low - margin * width, high + margin * width
    with np.errstate(divide="ignore", invalid="ignore"):
        positive, negative = low > 0, high < 0
        wide_low = np.where(positive & (wide_low <= 0), low * (low / high) ** margin, wide_low)
        wide_high = np.where(negative & (wide_high >= 0), high * (high / low) ** margin, wide_high)
    wide_low = np.where(low == 0, 0.0, wide_low)
    wide_high = np.where(high == 0, 0.0, wide_high)
    return wide_low, wide_high


def fault(expr: Expression, where: Region) -> bool:
    """Whether ``expr`` may fault (see the module docstring) somewhere in the box ``where``."""
    if not PARTIAL.intersection(node[0] for node in expr.nodes):
        return False
    return _fault(expr, tuple(map(float, where[0])), tuple(map(float, where[1])))


@functools.lru_cache(maxsize=4096)  # pooling asks it of every candidate for every member
def _fault(expr: Expression, low_end: Tuple[float, ...], high_end: Tuple[float, ...]) -> bool:
    where = np.array(low_end), np.array(high_end)
    used = sorted({int(node[1]) for node in expr.nodes if node[0] == "var"})
    low, high = where[0][None, :].copy(), where[1][None, :].copy()
    boxes = 1
    while True:
        bad = _bounds(expr, low, high)[2]
        if not bad.any():
            return False
        if not used or boxes + bad.sum() > MAX_BOXES:
            return True
        # Halve every box that may fault along its widest used input, relative to the region.
        low, high = low[bad], high[bad]
        scale = np.maximum(where[1] - where[0], 1e-300)[used]
        axis = np.asarray(used)[np.argmax((high[:, used] - low[:, used]) / scale, axis=1)]
        middle = 0.5 * (low[np.arange(len(low)), axis] + high[np.arange(len(low)), axis])
        if not np.isfinite(middle).all():
            return True
        upper_low, lower_high = low.copy(), high.copy()
        upper_low[np.arange(len(low)), axis] = middle
        lower_high[np.arange(len(low)), axis] = middle
        low, high = np.concatenate([low, upper_low]), np.concatenate([lower_high, high])
        boxes += len(upper_low)


def saturated_quotients(expr: Expression, where: Region) -> Expression:
    """``expr`` with each analytic quotient ``aq(a, b)`` whose ``|b|`` is at least :data:`SATURATED`
    everywhere in the box ``where`` written as the division it stands in for, ``a / b`` (``a / -b``
    where ``b`` is negative); ``expr`` itself where there is none. A search writes ``x / (K + x)``
    as ``aq(c x, d (K + x))`` with a large ``d``, which prints as neither; the divisor keeps its
    sign in the region, so the division has no pole there."""
    if "aq" not in {node[0] for node in expr.nodes}:
        return expr
    low, high = where[0][None, :].astype(np.float64), where[1][None, :].astype(np.float64)
    signs = {}
    for i, node in enumerate(expr.nodes):
        if node[0] == "aq":
            divisor = expr.subtree(i + 1 + len(expr.subtree(i + 1).nodes))
            lo, hi, bad = _bounds(divisor, low, high)
            if not bad[0] and (lo[0] >= SATURATED or hi[0] <= -SATURATED):
                signs[i] = 1 if lo[0] > 0 else -1
    if not signs:
        return expr
    nodes = list(expr.nodes)
    for i in sorted(signs, reverse=True):  # later nodes first, so that earlier indices stay put
        current = Expression(tuple(nodes), expr.n_inputs)
        divisor_at = i + 1 + len(current.subtree(i + 1).nodes)
        nodes[i] = ("div",)
        if signs[i] < 0:
            nodes.insert(divisor_at, ("neg",))
    return Expression(tuple(nodes), expr.n_inputs)


def _bounds(expr: Expression, low: np.ndarray, high: np.ndarray) -> Bounds:
    """Per box (rows of ``low``, ``high``, each (boxes, D)): bounds on ``expr``'s values and
    whether it may fault there."""
    n = low.shape[0]
    none = np.zeros(n, dtype=bool)
    with np.errstate(all="ignore"):
        lo, hi, bad = expr.fold(var=lambda j: (low[:, j], high[:, j], none),
                                const=lambda k, c: (np.full(n, c), np.full(n, c), none),
                                unary=_unary, binary=_binary)
    return lo, hi, bad | np.isnan(lo) | np.isnan(hi)


def _contains_zero(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    # Within 1e-9 of the operand's own scale counts as zero: a divisor of 1e-300 is a pole in float32.
    tolerance = 1e-9 * np.maximum(np.abs(lo), np.abs(hi))
    return (lo <= tolerance) & (hi >= -tolerance)


def _monotone(f, lo, hi, increasing=True):
    return (f(lo), f(hi)) if increasing else (f(hi), f(lo))


def _products(alo, ahi, blo, bhi):
    p = np.stack([alo * blo, alo * bhi, ahi * blo, ahi * bhi])
    p = np.where(np.isnan(p), 0.0, p)  # 0 * inf: the zero end of one interval times the other's infinite end
    return p.min(axis=0), p.max(axis=0)


def _periodic_max(lo, hi, peak):
    """Whether [lo, hi] holds a point ``peak + 2 pi k``."""
    return np.floor((hi - peak) / (2 * math.pi)) >= np.ceil((lo - peak) / (2 * math.pi))


def _unary(op: str, a: Bounds) -> Bounds:
    lo, hi, bad = a
    if op == "neg":
        return -hi, -lo, bad
    if op in ("abs", "square", "sqrtabs", "logabs", "cosh"):
        zero = _contains_zero(lo, hi)
        mag_lo, mag_hi = np.where(zero, 0.0, np.minimum(np.abs(lo), np.abs(hi))), np.maximum(np.abs(lo), np.abs(hi))
        if op == "abs":
            return mag_lo, mag_hi, bad
        if op == "square":
            return mag_lo ** 2, mag_hi ** 2, bad
        if op == "sqrtabs":
            return np.sqrt(mag_lo), np.sqrt(mag_hi), bad
        if op == "logabs":
            return np.log(mag_lo), np.log(mag_hi), bad | zero
        return np.cosh(mag_lo), np.cosh(mag_hi), bad | (mag_hi > EXP_LIMIT)
    if op in ("sin", "cos"):
        shift = 0.0 if op == "sin" else math.pi / 2  # cos(x) = sin(x + pi / 2)
        slo, shi = lo + shift, hi + shift
        ends = np.stack([np.sin(slo), np.sin(shi)])
        top = np.where(_periodic_max(slo, shi, math.pi / 2), 1.0, ends.max(axis=0))
        bottom = np.where(_periodic_max(slo, shi, -math.pi / 2), -1.0, ends.min(axis=0))
        wide = ~np.isfinite(slo) | ~np.isfinite(shi) | (shi - slo >= 2 * math.pi)
        return np.where(wide, -1.0, bottom), np.where(wide, 1.0, top), bad
    if op == "tan":
        pole = np.floor((hi - math.pi / 2) / math.pi) >= np.ceil((lo - math.pi / 2) / math.pi)
        return np.tan(lo), np.tan(hi), bad | pole | ~np.isfinite(lo) | ~np.isfinite(hi)
    if op == "exp":
        return np.exp(lo), np.exp(np.minimum(hi, EXP_LIMIT)), bad | (hi > EXP_LIMIT)
    if op == "sinh":
        return np.sinh(lo), np.sinh(hi), bad | (np.maximum(np.abs(lo), np.abs(hi)) > EXP_LIMIT)
    if op == "log":
        return np.log(np.maximum(lo, 0.0)), np.log(hi), bad | (lo <= 1e-300)
    if op == "log1p":
        return np.log1p(np.maximum(lo, -1.0)), np.log1p(hi), bad | (lo <= -1.0)
    if op == "sqrt":
        return np.sqrt(np.maximum(lo, 0.0)), np.sqrt(hi), bad | (lo < 0)
    if op in ("asin", "acos"):  # the evaluators clamp the argument to [-1, 1]
        clo, chi = np.clip(lo, -1, 1), np.clip(hi, -1, 1)
        return (*_monotone(np.arcsin if op == "asin" else np.arccos, clo, chi, op == "asin"), bad)
    functions = {"atan": np.arctan, "tanh": np.tanh, "cbrt": np.cbrt, "ceil": np.ceil, "floor": np.floor}
    return (*_monotone(functions[op], lo, hi), bad)


def _binary(op: str, a: Bounds, b: Bounds) -> Bounds:
    (alo, ahi, abad), (blo, bhi, bbad) = a, b
    bad = abad | bbad
    if op == "add":
        return alo + blo, ahi + bhi, bad
    if op == "sub":
        return alo - bhi, ahi - blo, bad
    if op == "mul":
        return (*_products(alo, ahi, blo, bhi), bad)
    if op == "div":
        zero = _contains_zero(blo, bhi)
        return (*_products(alo, ahi, 1.0 / bhi, 1.0 / blo), bad | zero)
    if op == "aq":  # a / sqrt(1 + b^2): the divisor is at least 1
        zero = _contains_zero(blo, bhi)
        mag_lo = np.where(zero, 0.0, np.minimum(np.abs(blo), np.abs(bhi)))
        mag_hi = np.maximum(np.abs(blo), np.abs(bhi))
        return (*_products(alo, ahi, 1.0 / np.sqrt(1 + mag_hi ** 2), 1.0 / np.sqrt(1 + mag_lo ** 2)), bad)
    if op in ("pow", "powabs"):  # a^b = exp(b log a), for a base kept positive
        if op == "powabs":
            zero = _contains_zero(alo, ahi)
            alo, ahi = np.where(zero, 0.0, np.minimum(np.abs(alo), np.abs(ahi))), np.maximum(np.abs(alo), np.abs(ahi))
        # A base of zero is defined for a positive exponent only (0^b = 0).
        base_bad = (alo < 0) | ((alo <= 1e-300) & (blo <= 0))
        llo, lhi = np.log(np.maximum(alo, 0.0)), np.log(ahi)
        elo, ehi = _products(llo, lhi, blo, bhi)
        return np.exp(elo), np.exp(np.minimum(ehi, EXP_LIMIT)), bad | base_bad | (ehi > EXP_LIMIT)
    if op == "fmin":
        return np.minimum(alo, blo), np.minimum(ahi, bhi), bad
    return np.maximum(alo, blo), np.maximum(ahi, bhi), bad  # fmax
