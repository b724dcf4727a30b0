"""What a symbolic ensemble keeps between MBRL-lib's calls: the trainer's batches that no round has
fitted yet, and the scores that rank its current members."""
import hashlib
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np
import torch

from mbrl_symbolic.fitting import canonical_rows

Rows = Tuple[np.ndarray, np.ndarray]


def fingerprint(data: Sequence[Rows]) -> str:
    """A digest of each member's rows, which tells a round's rows from another's."""
    return hashlib.sha256(b"".join(x.tobytes() + y.tobytes() for x, y in data)).hexdigest()


class PendingRows:
    """The trainer's bootstrap batches since the last round: every epoch of a round brings the same
    rows, so only rows that differ from the ones last fitted start a round.

    Attributes:
        fingerprint: the digest of the rows the last round fitted ("" before any).
    """

    def __init__(self, members: int):
        self.members = members
        self.fingerprint = ""
        self._batches: List[Rows] = []

    def add(self, x: np.ndarray, y: np.ndarray) -> None:
        """One batch: inputs (E, B, in) and targets (E, B, out)."""
        self._batches.append((x, y))

    def __bool__(self) -> bool:
        return bool(self._batches)

    def take(self) -> Optional[Rows]:
        """The batches' rows, (E, N, in) and (E, N, out), when they are not the last round's;
        None (and the batches dropped) when they are."""
        if not self._batches:
            return None
        x = np.concatenate([b[0] for b in self._batches], axis=1)
        y = np.concatenate([b[1] for b in self._batches], axis=1)
        if fingerprint([canonical_rows(x[m], y[m]) for m in range(self.members)]) == self.fingerprint:
            self._batches = []  # a later epoch of the same round
            return None
        return x, y

    def fitted(self, data: Sequence[Rows]) -> None:
        """A round fitted these canonical rows per member: the batches are done."""
        self.fingerprint, self._batches = fingerprint(data), []

    def restored(self, digest: str) -> None:
        """A model file's rows: nothing pending."""
        self.fingerprint, self._batches = digest, []


class EliteScores:
    """Each member's mean evaluation score since the expressions last changed, which ranks the
    elites. MBRL-lib's trainer ranks a member by its best score of the round, which can belong to
    the previous round's expressions; these are the current expressions' own."""

    def __init__(self, members: int):
        self.members = members
        self._sums: Optional[torch.Tensor] = None
        self._count, self._version = 0, -1

    def record(self, version: int, score: torch.Tensor) -> None:
        """Adds an evaluation's (E, B, out) scores of expressions version ``version``."""
        if self._sums is None or self._version != version:
            self._sums, self._count, self._version = torch.zeros(self.members, dtype=torch.float64), 0, version
        self._sums = self._sums + score.double().sum(dim=(1, 2)).cpu()
        self._count += score[0].numel()

    def clear(self) -> None:
        self._sums = None

    def ranked(self, version: int) -> Optional[List[int]]:
        """The members, best first, when expressions version ``version`` was scored; else None."""
        if self._sums is None or self._version != version:
            return None
        return torch.argsort(self._sums / self._count, stable=True).tolist()


def score(mean: torch.Tensor, logvar: Optional[torch.Tensor], target: torch.Tensor) -> torch.Tensor:
    """Elementwise squared error of ``mean``, or the Gaussian negative log-likelihood with ``logvar``."""
    error = (mean - target.to(mean.dtype)) ** 2
    if logvar is None:
        return error
    return 0.5 * (math.log(2 * math.pi) + logvar + error / logvar.exp())
