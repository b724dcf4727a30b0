"""The planner's fast path: every member's expressions as one generated C function
(:mod:`.c_source`), compiled once per set of expressions with the system's C compiler and called
through ctypes (:mod:`.c_build`).

One call evaluates each row with the member it is routed to and applies the guard (non-finite
values replaced and counted, the clip band) on the CPU, in the rows' precision as the torch path
does: float32 rows (the planner's) in float, float64 rows in double. With ``threads`` > 1 a large
batch is split into that many contiguous chunks, each run by the same function on a thread of a
standard-library pool (ctypes releases the GIL during the call), so the planner's batches use the
cores that the search used. The constants are passed at every call, so refitted constants need no
rebuild; the shared library is cached by the hash of its source. Without a C compiler, or on any
other device, or when gradients are needed, the traced torch path serves instead (one log line).
"""
import concurrent.futures
import ctypes
import logging
import time
from typing import Dict, Optional, Sequence, Tuple

import torch

from mbrl_symbolic.expression import Expression

from .base import Evaluator
from .c_build import build
from .c_source import c_source
from .guard import OutputGuard
from .traced import TracedEvaluator

log = logging.getLogger(__name__)


class CompiledEvaluator(Evaluator):
    """The traced torch evaluator, plus a compiled C function for :meth:`routed` on CPU rows that
    need no gradient (the planner's calls under ``torch.no_grad``). The library is built on the
    first such call; ``build_seconds`` records what that cost (0 when cached).

    Args:
        members (sequence of sequences of Expression): ``members[m][o]``.
        threads (int): threads of a call's C loop; a batch is split only where each thread gets at
            least ``MIN_ROWS_PER_THREAD`` rows, since a smaller share costs more to hand over
            than it saves.
    """

    MIN_ROWS_PER_THREAD = 2048
    _unavailable_logged = False

    def __init__(self, members: Sequence[Sequence[Expression]], threads: int = 1):
        super().__init__(members)
        if int(threads) < 1:
            raise ValueError(f"threads must be at least 1, got {threads}")
        self.torch = TracedEvaluator(members)
        self.threads = int(threads)
        self._pool: Optional[concurrent.futures.ThreadPoolExecutor] = None
        self._lib: Optional[ctypes.CDLL] = None
        self._failed = False
        self._positions_of: Dict[Tuple[int, ...], torch.Tensor] = {}
        self.build_seconds: Optional[float] = None

    def member(self, m: int, x: torch.Tensor, constants: torch.Tensor) -> torch.Tensor:
        return self.torch.member(m, x, constants)

    def routed(self, members: Sequence[int], x: torch.Tensor, constants: torch.Tensor, positions: torch.Tensor,
               guard: Optional[OutputGuard] = None) -> torch.Tensor:
        lib = None if x.device.type != "cpu" or (torch.is_grad_enabled() and (x.requires_grad or constants.requires_grad)) \
            or x.dtype not in (torch.float32, torch.float64) else self._library()
        if lib is None:
            return super().routed(members, x, constants, positions, guard)
        x = x.contiguous()
        positions = positions.to(torch.int64).contiguous()
        key = tuple(members)
        elites = self._positions_of.get(key)
        if elites is None:
            elites = self._positions_of[key] = torch.tensor(key, dtype=torch.int64)
        c = constants.detach().to(x.dtype).contiguous()
        if guard is None:
            low = torch.full((self.n_outputs,), -torch.inf, dtype=torch.float64)
            high, fallback = -low, torch.zeros(self.n_outputs, dtype=torch.float64)
        else:
            low, high, fallback = guard.output_low, guard.output_high, guard.output_fallback
        n = x.shape[0]
        out = torch.empty(n, self.n_outputs, dtype=x.dtype)
        fn = lib.routed_f32 if x.dtype == torch.float32 else lib.routed_f64
        row_in, row_out = x.shape[1] * x.element_size(), self.n_outputs * out.element_size()
        row_position = positions.element_size()

        def rows(begin: int, end: int) -> int:  # the C loop on rows [begin, end)
            return fn(x.data_ptr() + begin * row_in, end - begin, positions.data_ptr() + begin * row_position,
                      elites.data_ptr(), len(key), c.data_ptr(), low.data_ptr(), high.data_ptr(), fallback.data_ptr(),
                      out.data_ptr() + begin * row_out)

        chunks = max(1, min(self.threads, n // self.MIN_ROWS_PER_THREAD))
        bounds = [n * k // chunks for k in range(chunks + 1)]
        if chunks == 1:
            results = [rows(0, n)]
        else:
            if self._pool is None:
                self._pool = concurrent.futures.ThreadPoolExecutor(self.threads - 1, "mbrl_symbolic_c")
            others = [self._pool.submit(rows, a, b) for a, b in zip(bounds[1:-1], bounds[2:])]
            results = [rows(bounds[0], bounds[1])] + [f.result() for f in others]
        if any(bad == -2 for bad in results):
            raise ValueError(f"positions must lie in [0, {len(key)}) and members in [0, {len(self.members)})")
        if any(bad < 0 for bad in results):
            raise MemoryError("the compiled planner path could not allocate its row order")
        if guard is not None:
            guard.nonfinite_outputs += sum(results)
        return out

    def _library(self) -> Optional[ctypes.CDLL]:
        if self._lib is None and not self._failed:
            start = time.perf_counter()
            try:
                self._lib = build(c_source(self.members))
                self.build_seconds = time.perf_counter() - start
            except (RuntimeError, OSError) as e:
                self._failed = True
                if not CompiledEvaluator._unavailable_logged:
                    CompiledEvaluator._unavailable_logged = True
                    log.info("compiled planner path unavailable (%s); planning runs on the torch path", e)
        return self._lib

    def __getstate__(self):
        # A loaded library and a thread pool do not pickle or deep-copy; both are made again on use.
        return {**self.__dict__, "_lib": None, "_pool": None}
