"""Residuals as small multilayer perceptrons, one per member, trained side by side in torch."""
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch
import torch.nn.functional as F

from mbrl_symbolic.checks import ConfigError, check_number

from .base import KEY, Fitted, ResidualFunction, ResidualLearner, float_lists, nested

# Held-out loss is checked this often (optimizer steps); the fit stops after PATIENCE checks
# without a 0.1 % improvement and keeps the best check's weights, but not within the first
# MIN_STEPS: a network often sits on a plateau for its first few hundred steps.
CHECK_EVERY = 100
PATIENCE = 5
MIN_STEPS = 1000
# A wider network is kept only where its held-out loss beats the narrower's by more than this share.
WIDTH_TOLERANCE = 0.01


class MemberMLPs(ResidualFunction):
    """Member ``m``'s residual: ``scale * mlp_m((x - mean_m) / std_m)``, SiLU hidden layers.

    Args:
        mean, std: (E, D) each member's input standardisation.
        weights: per layer (E, d_in, d_out); biases: per layer (E, d_out).
        scale: (out,) the residual targets' standard deviation per output.
    """

    kind = "mlp"

    def __init__(self, mean: torch.Tensor, std: torch.Tensor, weights: Sequence[torch.Tensor],
                 biases: Sequence[torch.Tensor], scale: torch.Tensor):
        self.mean, self.std, self.scale = mean, std, scale
        self.weights, self.biases = list(weights), list(biases)
        self._cast: Dict[torch.dtype, List[torch.Tensor]] = {}

    def _params(self, dtype: torch.dtype) -> List[torch.Tensor]:
        # The planner calls in float32: cast once per dtype rather than on every call.
        if dtype not in self._cast:
            self._cast[dtype] = [t.to(dtype) for t in [self.mean, self.std, self.scale, *self.weights, *self.biases]]
        return self._cast[dtype]

    def member(self, m: int, x: torch.Tensor) -> torch.Tensor:
        mean, std, scale, *rest = self._params(x.dtype)
        layers = len(self.weights)
        h = (x - mean[m]) / std[m]
        for i, (w, b) in enumerate(zip(rest[:layers], rest[layers:])):
            h = torch.addmm(b[m], h, w[m])
            if i < layers - 1:
                h = F.silu(h)
        return h * scale

    def to(self, device: torch.device) -> "MemberMLPs":
        self.mean, self.std, self.scale = (t.to(device) for t in (self.mean, self.std, self.scale))
        self.weights = [w.to(device) for w in self.weights]
        self.biases = [b.to(device) for b in self.biases]
        self._cast = {}
        return self

    def to_json(self) -> Dict[str, Any]:
        return {"kind": self.kind, "mean": nested(self.mean), "std": nested(self.std), "scale": nested(self.scale),
                "weights": [nested(w) for w in self.weights], "biases": [nested(b) for b in self.biases]}

    @staticmethod
    def from_json(doc: Dict[str, Any], members: int, in_size: int, out_size: int) -> "MemberMLPs":
        """Checks every array's shape and values; raises ValueError."""
        weights, biases = doc.get("weights"), doc.get("biases")
        if not isinstance(weights, list) or not isinstance(biases, list) or not weights or len(weights) != len(biases):
            raise ValueError("residual weights and biases must be equally long, non-empty lists of layers")
        mean = float_lists(doc.get("mean"), (members, in_size), "mean")
        std = float_lists(doc.get("std"), (members, in_size), "std")
        scale = float_lists(doc.get("scale"), (out_size,), "scale")
        w, b, width = [], [], in_size
        for i, (wi, bi) in enumerate(zip(weights, biases)):
            last = i == len(weights) - 1
            units = out_size if last else np.shape(bi)[-1] if np.ndim(bi) == 2 else -1
            w.append(float_lists(wi, (members, width, units), f"weights[{i}]"))
            b.append(float_lists(bi, (members, units), f"biases[{i}]"))
            width = units
        if np.any(std <= 0):
            raise ValueError("residual std must be positive")
        as_t = lambda a: torch.from_numpy(a)  # noqa: E731
        return MemberMLPs(as_t(mean), as_t(std), [as_t(a) for a in w], [as_t(a) for a in b], as_t(scale))


class MLPLearner(ResidualLearner):
    """Fits every member's :class:`MemberMLPs` at once with Adam on mini-batches of its own rows.

    The loss is the mean squared error on standardised residual targets plus ``penalty`` times the
    mean square of the prediction, which keeps the residual no larger than the data ask for (the
    laws stay the main explanation). With validation masks it trains until the held-out loss
    stops improving and keeps its best weights; with ``like`` it repeats that fit's width and steps.

    Args:
        hid_sizes (list of int): the candidate widths (units per hidden layer). With held-out rows
            every width is trained and the narrowest whose held-out loss is within
            :data:`WIDTH_TOLERANCE` of the lowest is kept: a narrow network generalises where the
            law leaves noise-like error on few rows, a wide one where it leaves smooth structure,
            and the planner evaluates every row through the kept one, so its width sets the
            residual's share of planning time.
        num_layers (int): hidden layers.
        max_steps (int): the most optimizer steps, a cap: the held-out loss stops a fit earlier
            (HalfCheetah-v4's after 100-200 steps at 1,000 transitions, InvertedDoublePendulum-v4's
            after about 10,000, which a cap of 5,000 cut short).
        penalty (float): weight of the residual's mean square in the loss; raise it to lean more on
            the laws.
        batch_size (int): rows per member and step.
        lr (float): Adam's learning rate.
        min_gain, min_r2_gain (float): how an output's residual is judged, and band_margin how far
            an output that carries one may leave its data's range
            (:class:`~mbrl_symbolic.residuals.ResidualLearner`).
    """

    def __init__(self, hid_sizes: Sequence[int] = (16, 64), num_layers: int = 2, max_steps: int = 20000,
                 penalty: float = 0.01, batch_size: int = 256, lr: float = 3e-3, min_gain: float = 0.1,
                 min_r2_gain: float = 1e-3, band_margin: float = 1.0):
        super().__init__(min_gain, min_r2_gain, band_margin)
        if isinstance(hid_sizes, (str, bytes)) or not isinstance(hid_sizes, Sequence) or not len(hid_sizes):
            raise ConfigError(f"{KEY}.hid_sizes must be a non-empty list of widths, e.g. [16, 64], got {hid_sizes!r}")
        for key, value in (*((f"hid_sizes[{i}]", w) for i, w in enumerate(hid_sizes)), ("num_layers", num_layers),
                           ("max_steps", max_steps), ("batch_size", batch_size)):
            check_number(f"{KEY}.{key}", value, low=1, integer=True)
        check_number(f"{KEY}.penalty", penalty, low=0)
        check_number(f"{KEY}.lr", lr, low=0, strict=True)
        self.hid_sizes = sorted({int(w) for w in hid_sizes})
        self.num_layers, self.max_steps = int(num_layers), int(max_steps)
        self.penalty, self.batch_size, self.lr = float(penalty), int(batch_size), float(lr)

    def fit(self, inputs: Sequence[np.ndarray], targets: Sequence[np.ndarray], seed: int,
            validation: Optional[Sequence[np.ndarray]] = None, like: Optional[Fitted] = None) -> Fitted:
        # A round starts inside MBRL-lib's evaluation, under torch.no_grad.
        with torch.enable_grad():
            if like is not None:
                return self._fit(inputs, targets, seed, None, int(like.form["hid_size"]), max(like.steps, 1))[0]
            if validation is None:  # nothing to choose on: the widest, for every step
                return self._fit(inputs, targets, seed, None, self.hid_sizes[-1], self.max_steps)[0]
            fits = [self._fit(inputs, targets, seed, validation, w, self.max_steps) for w in self.hid_sizes]
        lowest = min(loss for _, loss in fits)
        return next(fitted for fitted, loss in fits if loss <= (1 + WIDTH_TOLERANCE) * lowest)

    def _fit(self, inputs: Sequence[np.ndarray], targets: Sequence[np.ndarray], seed: int,
             validation: Optional[Sequence[np.ndarray]], hid_size: int, limit: int) -> Tuple[Fitted, float]:
        """One width's fit, and its best held-out loss (inf without held-out rows)."""
        members, width, out = len(inputs), inputs[0].shape[1], targets[0].shape[1]
        gen = torch.Generator().manual_seed(int(seed))
        mean = torch.as_tensor(np.stack([a.mean(0) for a in inputs]))
        std = torch.as_tensor(np.stack([a.std(0) for a in inputs]))
        std = torch.where(std > 1e-12, std, torch.ones_like(std))
        scale = torch.as_tensor(np.concatenate(targets).std(0))
        scale = torch.where(scale > 1e-300, scale, torch.ones_like(scale))
        # Training runs in float32, as the planner does; standardised once, rows padded to one block.
        n = max(len(a) for a in inputs)
        x = torch.zeros(members, n, width)
        y = torch.zeros(members, n, out)
        for m, (a, t) in enumerate(zip(inputs, targets)):
            x[m, :len(a)] = ((torch.as_tensor(a) - mean[m]) / std[m]).float()
            y[m, :len(a)] = (torch.as_tensor(t) / scale).float()
        # Members may hold different numbers of rows: masks over the padded block, padding in neither.
        held = torch.zeros(members, n, dtype=torch.bool)
        train = []
        for m, a in enumerate(inputs):
            if validation is not None:
                held[m, :len(a)] = torch.as_tensor(validation[m])
            train.append((~held[m, :len(a)]).nonzero().squeeze(1))
        count = torch.tensor([len(t) for t in train], dtype=torch.float32).unsqueeze(1)
        train_rows = torch.stack([torch.cat([t, t.new_zeros(n - len(t))]) for t in train])  # (E, n), padded
        sizes = [width] + [hid_size] * self.num_layers + [out]
        params = [((torch.rand(members, a, b, generator=gen) * 2 - 1) / a ** 0.5).requires_grad_()
                  for a, b in zip(sizes[:-1], sizes[1:])]
        params += [torch.zeros(members, 1, b, requires_grad=True) for b in sizes[1:]]
        layers = len(sizes) - 1
        optimizer = torch.optim.Adam(params, lr=self.lr)
        best, best_step, best_state, stale, step = np.inf, 0, None, 0, 0
        every = torch.arange(members).unsqueeze(1)
        while step < limit:
            k = (torch.rand(members, self.batch_size, generator=gen) * count).long()
            rows = train_rows.gather(1, k)
            h = _forward(x[every, rows], params[:layers], params[layers:])
            loss = ((h - y[every, rows]) ** 2).mean() + self.penalty * (h ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            step += 1
            if validation is not None and step % CHECK_EVERY == 0:
                with torch.no_grad():
                    error = sum(float(((_forward(x[m:m + 1, h], [w[m:m + 1] for w in params[:layers]],
                                                 [b[m:m + 1] for b in params[layers:]]) - y[m:m + 1, h]) ** 2).mean())
                                for m, h in enumerate(held))
                if error < best * 0.999:
                    stale = 0
                    best, best_step, best_state = error, step, [t.detach().clone() for t in params]
                else:
                    stale += 1
                    if stale >= PATIENCE and step >= MIN_STEPS:
                        break
        final = [t.detach() for t in params] if best_state is None else best_state
        final = [t.double() for t in final]
        function = MemberMLPs(mean, std, final[:layers], [b.squeeze(1) for b in final[layers:]], scale)
        return Fitted(function, step if best_state is None else best_step, {"hid_size": hid_size}), best


def _forward(h: torch.Tensor, weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor]) -> torch.Tensor:
    """Every member's network on its own rows: ``h`` (E, B, d_in) to (E, B, out)."""
    for i, (w, b) in enumerate(zip(weights, biases)):
        h = torch.baddbmm(b, h, w)
        if i < len(weights) - 1:
            h = F.silu(h)
    return h
