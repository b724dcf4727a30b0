"""Training rounds: one output's search (:mod:`.output`), a whole round (:mod:`.round`) and the
multi-step fine-tuning of constants (:mod:`.multistep`)."""
from .output import (FitSettings, OutputFit, compact, fit_output, has_pole, refit_constants, reuse,
                     without_negligible_constants)
from .round import RoundResult, canonical_rows, fit_round, out_of_bag

__all__ = ["FitSettings", "OutputFit", "RoundResult", "canonical_rows", "compact", "fit_output", "fit_round", "has_pole", "out_of_bag",
           "refit_constants", "reuse", "without_negligible_constants"]
