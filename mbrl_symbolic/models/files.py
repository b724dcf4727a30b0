"""A symbolic ensemble's state, in one place: the state dict's extra state, the model file (JSON,
no pickle) and the equations written next to it."""
import logging
import pathlib
from typing import Any, Dict, List, Optional, Union

import sympy
import torch

from mbrl_symbolic import persistence
from mbrl_symbolic.evaluation import DataSupport, LogVariance
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.persistence import ModelFileError, ModelState
from mbrl_symbolic.report import markdown, report

log = logging.getLogger(__name__)


class ModelFiles:
    """What :class:`~mbrl_symbolic.SymbolicEnsemble` saves, loads and reports: its expressions,
    elites, guard band, rounds, candidates and noise models (:class:`~mbrl_symbolic.persistence.ModelState`)."""

    def noise_expressions(self) -> List[List[Expression]]:
        """The ``[member][output]`` log-variance expressions (empty for a deterministic ensemble)."""
        return [] if self._noise is None else self._noise.members

    def get_extra_state(self) -> Dict[str, Any]:
        g = self.guard
        state = ModelState(self.expressions(), list(self.elite_models), g.output_low.tolist(), g.output_high.tolist(),
                           g.output_fallback.tolist(), self.fit_rounds, self._fingerprint, self.fronts, self.errors,
                           self.noise_expressions(), None if self._noise is None or self._noise.support is None
                           else self._noise.support.to_json())
        return persistence.to_document(state, self.in_size, self.out_size)

    def set_extra_state(self, state: Dict[str, Any]):
        parsed = persistence.from_document(state, self.in_size, self.out_size, self.num_members)
        if (self._noise is not None) != bool(parsed.logvars):  # checked before anything changes
            raise ModelFileError("the file's noise model (logvars) does not fit this model: a probabilistic model "
                                 "needs one, a deterministic one must have none")
        self._set_expressions(parsed.members)
        self.elite_models = parsed.elite_models
        for name in ("output_low", "output_high", "output_fallback"):
            getattr(self.guard, name).copy_(torch.tensor(getattr(parsed, name), dtype=torch.float64))
        self.fit_rounds, self._fingerprint, self._pending = parsed.fit_rounds, parsed.fingerprint, []
        self.fronts, self.errors = parsed.fronts, parsed.errors
        if self._noise is not None:
            support = None if parsed.support is None else DataSupport.from_json(parsed.support, self.device)
            self._noise = LogVariance(parsed.logvars, self.device, support)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # The constants' shape depends on the expressions: rebuild them before torch copies values.
        key = prefix + "_extra_state"
        if key in state_dict:
            self.set_extra_state(state_dict[key])
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def save(self, save_dir: Union[str, pathlib.Path]):
        """Writes the model (JSON, no pickle) and the equations as JSON and Markdown."""
        self._ensure_fitted()
        equations = self.equation_report()
        persistence.write_model(pathlib.Path(save_dir), self.get_extra_state(), equations, markdown(equations))
        for entry in equations["members"]:
            if entry["elite"]:
                shown = dict(entry["equations"], **({"reward": entry["reward_law"]["equation"]}
                                                     if "reward_law" in entry else {}))
                log.info("member %d equations: %s", entry["member"],
                         "; ".join(f"{lhs} = {rhs}" for lhs, rhs in shown.items()))

    def load(self, load_dir: Union[str, pathlib.Path]):
        """Loads a model written by :meth:`save`; raises :class:`ModelFileError` if it is unusable."""
        path = pathlib.Path(load_dir) / persistence.MODEL_FNAME
        try:
            self.set_extra_state(persistence.read_document(path))
        except ModelFileError as e:
            raise ModelFileError(f"{path}: {e}") from e

    def equations(self, member: Optional[int] = None, digits: Optional[int] = None) -> List[sympy.Eq]:
        """Per output, ``name' = ...`` (or ``reward = ...``) in the raw input variables.

        Args:
            member (int, optional): which member; defaults to the best elite.
            digits (int, optional): significant digits to round constants to.
        """
        self._ensure_fitted()
        member = self.elite_models[0] if member is None else int(member)
        return self.variables.equations(self.expressions()[member], digits or 0)

    def equation_report(self, digits: int = 4) -> Dict[str, Any]:
        """Every member's equations (text and LaTeX) and the elites, as written to ``equations.json``,
        with each output's held-out errors inside and beyond the fitted rows and each member's reward
        law over the next observation when this process fitted the model (a loaded model file holds
        neither: its reward is the composed expression)."""
        self._ensure_fitted()
        last = self.last_round
        held_out = () if last is None else (last.inside, last.beyond)
        return report(self.expressions(), self.elite_models, self.variables, self.fit_rounds, digits,
                      self.fronts, self.noise_expressions(), held_out, () if last is None else last.reward_laws,
                      self.time_bound_fits)
