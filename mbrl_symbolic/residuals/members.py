"""What the laws leave, per member and output: which outputs carry a learned residual, judged on
rows the residual was not trained on, and the residual itself, fading beyond the member's data."""
import logging
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch

from mbrl_symbolic.evaluation import DataSupport, Evaluator

from .base import ResidualFunction, ResidualLearner, float_lists

log = logging.getLogger(__name__)

# A member's rows are split by distinct row (bootstrap rows repeat), this share held out.
HELD_OUT = 0.2
# Fewer distinct rows than this say too little to judge a residual on: the member stays pure.
MIN_ROWS = 30


class Residuals:
    """Every member's residual on the outputs it was kept for, times a weight that is 1 inside the
    member's box of fitted inputs and falls as ``exp(-d^2 / 2)`` beyond it (``d``: the distance
    past the box in the member's input standard deviations, :class:`DataSupport`), so that where
    the data end the laws carry the model alone and the planner finds no residual edge to exploit.

    Args:
        function: the learned residuals, (B, D) -> (B, out) per member.
        keep: (E, out) whether member ``m``'s output ``o`` carries its residual.
        support: each member's input box.
        law_r2, with_residual_r2: (E, out) the share of held-out variance the law explains, and the
            law with its residual, on the rows the judge held out (NaN where unjudged).
    """

    def __init__(self, function: ResidualFunction, keep: torch.Tensor, support: DataSupport,
                 law_r2: np.ndarray, with_residual_r2: np.ndarray):
        self.function, self.support = function, support
        self.keep = keep.to(torch.bool)
        self._carrying = self.keep.any(dim=1).tolist()  # per member, read once, not on every planner call
        self.law_r2, self.with_residual_r2 = np.asarray(law_r2, float), np.asarray(with_residual_r2, float)

    def member(self, m: int, x: torch.Tensor) -> torch.Tensor:
        """Member ``m``'s residual on rows ``x`` (B, D): (B, out), in ``x``'s dtype."""
        return self.function.member(m, x) * self.support.weight(m, x) * self.keep[m].to(x.dtype)

    def values(self, m: int, x: np.ndarray) -> np.ndarray:
        """:meth:`member` on NumPy rows (N, D): (N, out) float64, for the noise models' fit."""
        with torch.no_grad():
            return self.member(m, torch.as_tensor(x, dtype=torch.float64, device=self.keep.device)).cpu().numpy()

    def routed(self, members: Sequence[int], x: torch.Tensor, positions: torch.Tensor) -> torch.Tensor:
        """Row ``i`` through member ``members[positions[i]]``: (B, out)."""
        out = x.new_zeros(x.shape[0], self.keep.shape[1])
        for k, m in enumerate(members):
            if not self._carrying[m]:
                continue
            rows = (positions == k).nonzero().squeeze(1)
            if rows.numel():
                out = out.index_copy(0, rows, self.member(m, x[rows]))
        return out

    def margins(self, wide: float, narrow: float) -> np.ndarray:
        """The guard's band margin per output (out,): ``narrow`` where any member carries a residual
        (the law is a stand-in there, not trusted beyond the data), ``wide`` elsewhere."""
        return np.where(self.keep.any(dim=0).cpu().numpy(), narrow, wide)

    def explained(self) -> Dict[str, Any]:
        """``keep``, ``law_r2`` and ``with_residual_r2`` as ``[m][o]`` lists, for the equations' report."""
        return {"keep": self.keep.cpu().tolist(), "law_r2": self.law_r2.tolist(),
                "with_residual_r2": self.with_residual_r2.tolist()}

    def to(self, device: torch.device) -> "Residuals":
        self.function.to(device)
        self.support.to(device)
        self.keep = self.keep.to(device)
        return self

    def to_json(self) -> Dict[str, Any]:
        support = self.support.to_json()
        return {"function": self.function.to_json(), "keep": self.keep.cpu().tolist(),
                "low": support["low"], "high": support["high"], "scale": support["scale"],
                "law_r2": _nullable(self.law_r2), "with_residual_r2": _nullable(self.with_residual_r2)}

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Residuals) and self.to_json() == other.to_json()

    @staticmethod
    def from_json(doc: Any, members: int, in_size: int, out_size: int, device: torch.device) -> "Residuals":
        """Checks the document; raises ValueError naming what is wrong."""
        from .mlp import MemberMLPs  # the one learner so far; a second one adds a registry here

        if not isinstance(doc, dict) or not isinstance(doc.get("function"), dict) \
                or doc["function"].get("kind") != MemberMLPs.kind:
            raise ValueError(f"residuals must be an object with a function of kind {MemberMLPs.kind!r}")
        keep = doc.get("keep")
        if not isinstance(keep, list) or len(keep) != members or any(
                not isinstance(row, list) or len(row) != out_size or any(type(k) is not bool for k in row)
                for row in keep):
            raise ValueError(f"residual keep must be {members} lists of {out_size} booleans")
        box = [float_lists(doc.get(k), (members, in_size), k) for k in ("low", "high", "scale")]
        r2 = [np.array([[np.nan if v is None else v for v in row] for row in doc.get(k) or []], dtype=float)
              for k in ("law_r2", "with_residual_r2")]
        if any(a.shape != (members, out_size) for a in r2):
            raise ValueError(f"residual law_r2 and with_residual_r2 must be {members} lists of {out_size} numbers")
        function = MemberMLPs.from_json(doc["function"], members, in_size, out_size).to(device)
        support = DataSupport(*box, device)
        return Residuals(function, torch.tensor(keep, device=device), support, *r2)


def _nullable(values: np.ndarray) -> List[List[Optional[float]]]:
    return [[None if not np.isfinite(v) else float(v) for v in row] for row in values]


def held_out_rows(x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A mask (N,) of about :data:`HELD_OUT` of the distinct rows of ``x`` (N, D), every copy of a
    held-out row included, so that no held-out row was also trained on."""
    _, which = np.unique(x, axis=0, return_inverse=True)
    which = which.ravel()
    distinct = which.max() + 1
    held = rng.permutation(distinct)[: max(1, int(round(HELD_OUT * distinct)))]
    return np.isin(which, held)


def fit_residuals(learner: ResidualLearner, inputs: Sequence[np.ndarray], targets: Sequence[np.ndarray],
                  laws: Sequence[np.ndarray], seed: int, device: torch.device, names: Sequence[str] = ()
                  ) -> Optional[Residuals]:
    """Each member's residual on what its laws leave, kept where it earns its place.

    Member ``m``'s residual is trained on ``targets[m] - laws[m]`` (N_m, out) over ``inputs[m]``
    (N_m, D) less a held-out share of its distinct rows (:func:`held_out_rows`). Output ``o``
    keeps it where, on those rows, it lowers the law's mean squared error by at least the learner's
    ``min_gain`` (a fraction) and by at least its ``min_r2_gain`` of the output's variance there. The function is
    then refitted on all rows for the steps the held-out loss chose. None when no output of any
    member keeps one: the model stays pure laws.
    """
    min_gain, min_r2_gain = learner.min_gain, learner.min_r2_gain
    rng = np.random.default_rng(seed)
    residual = [t - p for t, p in zip(targets, laws)]
    masks = [held_out_rows(x, rng) if len(np.unique(x, axis=0)) >= MIN_ROWS else None for x in inputs]
    if any(mask is None for mask in masks):
        log.info("residuals: a member has fewer than %d distinct rows, too few to judge one on; laws only", MIN_ROWS)
        return None
    members, out = len(inputs), residual[0].shape[1]
    variance = [np.maximum(t[mask].var(axis=0), 1e-300) for t, mask in zip(targets, masks)]
    if all(((r[mask] ** 2).mean(axis=0) < min_r2_gain * v).all() for r, mask, v in zip(residual, masks, variance)):
        log.info("residuals: every law leaves less than %.3g of its held-out variance; laws only", min_r2_gain)
        return None  # no residual could earn its place: skip training one
    start = time.perf_counter()
    first = learner.fit(inputs, residual, seed, validation=masks)
    keep = np.zeros((members, out), dtype=bool)
    law_r2, with_r2 = np.full((members, out), np.nan), np.full((members, out), np.nan)
    with torch.no_grad():
        for m, mask in enumerate(masks):
            x_held = torch.as_tensor(inputs[m][mask], dtype=torch.float64)
            left = residual[m][mask]
            after = left - first.function.member(m, x_held).numpy()
            law_mse, with_mse = (left ** 2).mean(axis=0), (after ** 2).mean(axis=0)
            law_r2[m], with_r2[m] = 1 - law_mse / variance[m], 1 - with_mse / variance[m]
            keep[m] = (with_mse <= (1 - min_gain) * law_mse) & (law_mse - with_mse >= min_r2_gain * variance[m])
    names = list(names) or [f"output {o}" for o in range(out)]
    log.debug("held-out R2 per member and output of the laws %s, with their residuals %s", law_r2.tolist(),
              with_r2.tolist())
    if not keep.any():
        log.info("residuals: no output's residual lowers its held-out error enough (judged in %.1f s); laws only",
                 time.perf_counter() - start)
        return None
    for o in np.flatnonzero(keep.any(axis=0)):
        log.info("residual on %s in %d of %d members: held-out R2 of the law %.4g, with the residual %.4g (medians)",
                 names[o], keep[:, o].sum(), members, np.median(law_r2[keep[:, o], o]),
                 np.median(with_r2[keep[:, o], o]))
    final = learner.fit(inputs, residual, seed, like=first)
    log.info("residuals: %d of %d member outputs carry one, trained in %.1f s (%s%d steps, then refitted on all rows); "
             "the %d outputs that carry one stay within their targets' range widened by %g times its width on each side",
             keep.sum(), keep.size, time.perf_counter() - start,
             "".join(f"{k} {v}, " for k, v in first.form.items()), first.steps, keep.any(axis=0).sum(), learner.band_margin)
    support = DataSupport.of(inputs, device)
    return Residuals(final.function.to(device), torch.as_tensor(keep, device=device), support, law_r2, with_r2)


def fit_member_residuals(learner: ResidualLearner, laws: Evaluator, data: Sequence[Tuple[np.ndarray, np.ndarray]],
                         seed: Tuple[int, int], device: torch.device, names: Sequence[str] = ()) -> Optional[Residuals]:
    """:func:`fit_residuals` on each member's rows ``data[m]`` (inputs (N_m, D), targets (N_m, out))
    and its laws ``laws`` (member ``m``'s at its initial constants), the rows where any of them is
    not finite left out; ``seed``: (run seed, round)."""
    constants = torch.tensor(laws.initial_constants, dtype=torch.float64)
    rows = []
    with torch.no_grad():
        for m, (x, y) in enumerate(data):
            law = laws.member(m, torch.as_tensor(x, dtype=torch.float64), constants).numpy()
            finite = np.isfinite(x).all(1) & np.isfinite(y).all(1) & np.isfinite(law).all(1)
            rows.append((x[finite], y[finite], law[finite]))
    inputs, targets, predicted = zip(*rows)
    state = int(np.random.SeedSequence(list(seed)).generate_state(1)[0])
    return fit_residuals(learner, inputs, targets, predicted, state, device, names)
