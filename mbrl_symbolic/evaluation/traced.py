"""Expressions as torch closures, one TorchScript-traced graph per member, device and dtype."""
import warnings
from typing import Callable, Dict, List, Sequence, Tuple

import torch

from mbrl_symbolic.expression import BINARY, UNARY, Expression

from .base import Evaluator
from .constants import constant_offsets

Program = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]

# acos and asin take their argument clamped to [-1, 1] (here and in the compiled path): Operon fits
# a law such as acos(1.00002*cos_theta) on rows inside the domain, and cosines and sines reach its
# edge, where the unclamped law would be NaN and the guard would put its fallback in its place.
TORCH_UNARY: Dict[str, Callable[[torch.Tensor], torch.Tensor]] = {
    "neg": torch.neg,
    "abs": torch.abs,
    "acos": lambda a: torch.acos(torch.clamp(a, -1.0, 1.0)),
    "asin": lambda a: torch.asin(torch.clamp(a, -1.0, 1.0)),
    "atan": torch.atan,
    "cbrt": lambda a: torch.sign(a) * torch.abs(a).pow(1.0 / 3.0),
    "ceil": torch.ceil,
    "cos": torch.cos,
    "cosh": torch.cosh,
    "exp": torch.exp,
    "floor": torch.floor,
    "log": torch.log,
    "logabs": lambda a: torch.log(torch.abs(a)),
    "log1p": torch.log1p,
    "sin": torch.sin,
    "sinh": torch.sinh,
    "sqrt": torch.sqrt,
    "sqrtabs": lambda a: torch.sqrt(torch.abs(a)),
    "square": torch.square,
    "tan": torch.tan,
    "tanh": torch.tanh,
}
TORCH_BINARY: Dict[str, Callable[[torch.Tensor, torch.Tensor], torch.Tensor]] = {
    "add": torch.add,
    "sub": torch.sub,
    "mul": torch.mul,
    "div": torch.div,
    "aq": lambda a, b: a / torch.sqrt(1.0 + b * b),
    "pow": torch.pow,
    "powabs": lambda a, b: torch.pow(torch.abs(a), b),
    "fmin": torch.fmin,
    "fmax": torch.fmax,
}
assert set(TORCH_UNARY) == set(UNARY) and set(TORCH_BINARY) == set(BINARY)


def compile_expression(expr: Expression, constant_offset: int) -> Program:
    """Returns ``f(x, c)``: ``x`` of shape (B, n_inputs), ``c`` the flat constant vector in which
    this expression's constants start at ``constant_offset``; output shape (B,)."""
    return expr.fold(var=_var_fn, const=lambda k, value: _const_fn(constant_offset + k),
                     unary=lambda op, a: _unary_fn(TORCH_UNARY[op], a),
                     binary=lambda op, a, b: _binary_fn(TORCH_BINARY[op], a, b))


class TracedEvaluator(Evaluator):
    """Each member's outputs as one closure ``(x, c) -> (B, n_outputs)``, traced with TorchScript on
    first use per device and dtype: the trace runs the same torch ops without the closures'
    per-node Python calls (about twice as fast for the planner's batches on CPU). Works on any
    device and dtype and keeps gradients."""

    def __init__(self, members: Sequence[Sequence[Expression]]):
        super().__init__(members)
        self._programs: List[Program] = [
            _stacked([compile_expression(expr, start) for expr, start in zip(row, starts)])
            for row, starts in zip(self.members, constant_offsets(self.members))]
        self._traced: Dict[Tuple[int, torch.device, torch.dtype], Program] = {}

    def member(self, m: int, x: torch.Tensor, constants: torch.Tensor) -> torch.Tensor:
        key = (m, x.device, x.dtype)
        fn = self._traced.get(key)
        if fn is None:
            example = (torch.zeros(2, self.n_inputs, dtype=x.dtype, device=x.device),
                       constants.detach().to(x.device, x.dtype))
            with warnings.catch_warnings():
                # torch 2.13 marks jit.trace deprecated; it still is the fastest CPU path here.
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                warnings.simplefilter("ignore", DeprecationWarning)
                fn = torch.jit.trace(self._programs[m], example, check_trace=False)
            self._traced[key] = fn
        return fn(x, constants.to(x.dtype))

    def untraced(self, m: int, x: torch.Tensor, constants: torch.Tensor) -> torch.Tensor:
        """Member ``m`` through its closures, without tracing (the reference for the traces)."""
        return self._programs[m](x, constants.to(x.dtype))

    def __getstate__(self):
        # Traced graphs do not pickle or deep-copy; they are rebuilt on first use.
        return {**self.__dict__, "_traced": {}}


def _stacked(programs: List[Program]) -> Program:
    return lambda x, c: torch.stack([f(x, c) for f in programs], dim=-1)


def _var_fn(j: int) -> Program:
    return lambda x, c: x[:, j]


def _const_fn(k: int) -> Program:
    # c of shape (n_constants, *batch) evaluates a batch of constant vectors at once (output
    # (*batch, B)): the least-squares Jacobian's shifted constants in one pass. Decided at trace time.
    return lambda x, c: c[k].expand(x.shape[0]) if c.dim() == 1 else c[k].unsqueeze(-1).expand(*c.shape[1:], x.shape[0])


def _unary_fn(fn, a: Program) -> Program:
    return lambda x, c: fn(a(x, c))


def _binary_fn(fn, a: Program, b: Program) -> Program:
    return lambda x, c: fn(a(x, c), b(x, c))
