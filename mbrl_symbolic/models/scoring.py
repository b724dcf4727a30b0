"""How MBRL-lib's trainer scores a symbolic ensemble and picks its elites."""
import math
from typing import Dict, Optional, Sequence, Tuple

import torch


class Scoring:
    """``loss``, ``eval_score`` and ``set_elite`` of :class:`~mbrl_symbolic.SymbolicEnsemble`:
    squared errors, or the Gaussian negative log-likelihood of a probabilistic ensemble."""

    def _score(self, model_in: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """Elementwise squared error, or Gaussian negative log-likelihood if probabilistic: (E, B, out)."""
        mean, logvar = self.forward(model_in, use_propagation=False)
        error = (mean - target.to(mean.dtype)) ** 2
        if logvar is None:
            return error
        return 0.5 * (math.log(2 * math.pi) + logvar + error / logvar.exp())

    def loss(self, model_in: torch.Tensor, target: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, Dict]:
        """Mean squared error (Gaussian NLL if probabilistic) of every member on its slice of the batch."""
        self._check_pair(model_in, target)
        return self._score(model_in, target).mean(), {}

    def eval_score(self, model_in: torch.Tensor, target: Optional[torch.Tensor] = None) -> Tuple[torch.Tensor, Dict]:
        """Non-reduced squared error (Gaussian NLL if probabilistic), (E, B, out_size), as
        ``ModelTrainer.evaluate`` expects; also recorded for :meth:`set_elite`."""
        self._check_pair(model_in, target)
        with torch.no_grad():
            score = self._score(model_in, target)
        if self._scores is None or self._scores[0] != self._version:
            self._scores = (self._version, torch.zeros(self.num_members, dtype=torch.float64), 0)
        version, total, count = self._scores
        self._scores = (version, total + score.double().sum(dim=(1, 2)).cpu(), count + score[0].numel())
        return score, {}

    def set_elite(self, elite_indices: Sequence[int]):
        """Keeps ``len(elite_indices)`` elites, best first: when the model was scored by
        :meth:`eval_score` since its last :meth:`update`, the members with the lowest mean of those
        scores (MBRL-lib's trainer ranks each member by its best score of the round, which can
        belong to the previous round's expressions); otherwise (e.g. a restored model) the given ones."""
        elites = [int(i) for i in elite_indices]
        if not elites or any(not 0 <= i < self.num_members for i in elites):
            raise ValueError(f"elite indices must be in [0, {self.num_members}), got {elites}.")
        if self._scores is not None and self._scores[0] == self._version:
            mean = self._scores[1] / self._scores[2]
            elites = torch.argsort(mean, stable=True)[: len(elites)].tolist()
        self.elite_models = elites

