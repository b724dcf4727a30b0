"""The residual protocol: how a learner of what the laws leave plugs into a symbolic ensemble.

A learner is configured in its constructor and learns in :meth:`ResidualLearner.fit` from every
member's rows at once (members differ in their bootstrap rows, so each member gets its own
function). What it returns, a :class:`ResidualFunction`, maps member ``m``'s raw inputs (B, D) to
its residual outputs (B, out) in torch, differentiably in the inputs, and writes itself as plain
JSON (a model file holds no pickle). One file per learner lives next to this one.
"""
import abc
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

import hydra
import numpy as np
import omegaconf
import torch

from mbrl_symbolic.checks import ConfigError, check_number

KEY = "dynamics_model.residual"
# What SymbolicEnsemble uses when given no residual node: the symbolic_residual group's default.
DEFAULT_LEARNER: Mapping[str, Any] = {"_target_": "mbrl_symbolic.residuals.MLPLearner"}

ResidualCfg = Union[Mapping[str, Any], omegaconf.DictConfig]


class ResidualFunction(abc.ABC):
    """Every member's learned residual: ``member(m, x)`` on raw inputs (B, D) gives (B, out), in
    ``x``'s dtype and on its device."""

    kind: str  # the ``kind`` field of its JSON document

    @abc.abstractmethod
    def member(self, m: int, x: torch.Tensor) -> torch.Tensor:
        """Member ``m`` on rows ``x`` (B, D): (B, out)."""

    @abc.abstractmethod
    def to_json(self) -> Dict[str, Any]:
        """The function as JSON-ready lists and numbers, with ``kind``."""

    @abc.abstractmethod
    def to(self, device: torch.device) -> "ResidualFunction":
        """Moves the function's tensors to ``device``."""


class ResidualLearner(abc.ABC):
    """Learns every member's residual function from its rows, and says how it is judged.

    Args:
        min_gain (float): an output keeps its residual only where it lowers the law's held-out
            error by at least this fraction.
        min_r2_gain (float): an output keeps its residual only where it also lowers the law's
            held-out error by at least this share of the output's held-out variance, so that an
            output its law explains stays a pure law.
        band_margin (float): an output that carries a residual in any member is clipped to its
            training targets' range widened by this many times its width on each side, instead of
            the guard's 10 (:class:`~mbrl_symbolic.evaluation.OutputGuard`). Its law is a stand-in,
            so beyond the data it is not trusted to extrapolate: on random MuJoCo rows a few inputs
            past the data's box sent such laws to the wide band's edge, and those few rows made
            most of the model's error. Pure laws keep the wide band.
    """

    def __init__(self, min_gain: float = 0.1, min_r2_gain: float = 1e-3, band_margin: float = 1.0):
        self.min_gain = check_number(f"{KEY}.min_gain", min_gain, low=0, high=1)
        self.min_r2_gain = check_number(f"{KEY}.min_r2_gain", min_r2_gain, low=0)
        self.band_margin = check_number(f"{KEY}.band_margin", band_margin, low=0)

    @abc.abstractmethod
    def fit(self, inputs: Sequence[np.ndarray], targets: Sequence[np.ndarray], seed: int,
            validation: Optional[Sequence[np.ndarray]] = None, like: Optional["Fitted"] = None) -> "Fitted":
        """Fits member ``m`` on ``inputs[m]`` (N_m, D) and residual targets ``targets[m]`` (N_m, out).

        Args:
            seed: seeds the fit (the same seed and rows give the same function).
            validation: per member, a boolean mask (N_m,) of rows held out of the fit, to stop it
                and choose its form on.
            like: a fit on held-out rows whose form and steps to repeat exactly, without held-out
                rows (the refit on all rows).
        """


class Fitted:
    """A learner's result: the function, how long it trained (``steps``) and the form the held-out
    rows chose (``form``, the learner's own, such as a network's width), which the refit on all rows
    repeats."""

    def __init__(self, function: ResidualFunction, steps: int, form: Optional[Mapping[str, Any]] = None):
        self.function, self.steps, self.form = function, int(steps), dict(form or {})


def float_lists(value: Any, shape: Sequence[int], name: str) -> np.ndarray:
    """``value`` as a finite float64 array of ``shape``; a ValueError names ``name`` otherwise."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"residual {name} must be numbers of shape {tuple(shape)}") from None
    if array.shape != tuple(shape) or not np.all(np.isfinite(array)):
        raise ValueError(f"residual {name} must be finite numbers of shape {tuple(shape)}, got shape {array.shape}")
    return array


def nested(array: torch.Tensor) -> List[Any]:
    return array.detach().cpu().double().tolist()


def build_learner(cfg: Optional[ResidualCfg]) -> Optional[ResidualLearner]:
    """The learner of a residual node (None: laws alone); a :class:`ConfigError` names a node that
    cannot be built."""
    if cfg is None:
        return None
    node = cfg if isinstance(cfg, omegaconf.DictConfig) else omegaconf.OmegaConf.create(dict(cfg))
    if "_target_" not in node:
        raise ConfigError(f"{KEY} needs a _target_ (e.g. symbolic_residual=mlp), or null for laws alone")
    try:
        learner = hydra.utils.instantiate(node)
    except ConfigError:
        raise
    except Exception as e:  # Hydra wraps the constructor's TypeError for an unknown key
        cause = e.__cause__ or e
        if isinstance(cause, ConfigError):
            raise cause from None
        raise ConfigError(f"{KEY}: {str(cause).splitlines()[0]}") from None
    if not isinstance(learner, ResidualLearner):
        raise ConfigError(f"{KEY}._target_ must be a mbrl_symbolic.residuals.ResidualLearner, got {type(learner).__name__}")
    return learner
