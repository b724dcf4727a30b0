"""The planner's fast path: every member's expressions as one generated C function, compiled once
per set of expressions with the system's C compiler and called through ctypes.

One call evaluates each row with the member it is routed to and applies the guard (non-finite
values replaced and counted, the clip band) on the CPU, in the rows' precision as the torch path
does: float32 rows (the planner's) in float, float64 rows in double. Rows go through a member's
expressions ``LANES`` at a time, so the compiler vectorizes the arithmetic and, where glibc's
libmvec is there, the math functions (8 floats or 4 doubles per AVX2 instruction). With
``threads`` > 1 a large batch is split into that many contiguous chunks, each run by the same
function on a thread of a standard-library pool (ctypes releases the GIL during the call), so the
planner's batches use the cores that the search used. The constants are passed at every call, so
refitted constants need no rebuild; the shared library is cached by the hash of its source.
Without a C compiler, or on any other device, or when gradients are needed, the traced torch path
serves instead (one log line).
"""
import concurrent.futures
import ctypes
import hashlib
import logging
import os
import pathlib
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from typing import Dict, Optional, Sequence, Tuple

import torch

from mbrl_symbolic.expression import ARITY, Expression

from .base import Evaluator
from .constants import constant_offsets
from .guard import OutputGuard
from .traced import TracedEvaluator

log = logging.getLogger(__name__)

# Math functions are called through aliases (``m_sin`` for libm's ``sin``, and so on) that the
# compiler does not know as builtins: it can then neither fold them (gcc folds sin(atan(x)) to a
# form that gives -1 for a NaN x where torch gives NaN) nor assume anything but what the
# declarations say. With glibc's libmvec the aliases are declared SIMD, so a block's loop runs on
# vectors (``_ZGVdN8v_sinf`` for 8 floats on AVX2); elsewhere the same source calls them one by one.
_LIBM_UNARY = ("acos", "asin", "atan", "cbrt", "cos", "cosh", "exp", "log", "log1p", "sin", "sinh", "tan", "tanh")
# Templates of one operation on operands {a} (and {b}) in the rows' precision: {s} is the C suffix
# of its functions ("f" for float rows, "" for double).
_C_UNARY = {
    **{name: f"m_{name}{{s}}({{a}})" for name in _LIBM_UNARY},
    "acos": "m_acos{s}(unit{s}({a}))", "asin": "m_asin{s}(unit{s}({a}))", "neg": "(-{a})", "abs": "fabs{s}({a})",
    "ceil": "ceil{s}({a})", "floor": "floor{s}({a})", "logabs": "m_log{s}(fabs{s}({a}))", "sqrt": "sqrt{s}({a})",
    "sqrtabs": "sqrt{s}(fabs{s}({a}))", "square": "sq{s}({a})",
}
_C_BINARY = {
    "add": "({a} + {b})", "sub": "({a} - {b})", "mul": "({a} * {b})", "div": "({a} / {b})", "aq": "aq{s}({a}, {b})",
    "pow": "m_pow{s}({a}, {b})", "powabs": "m_pow{s}(fabs{s}({a}), {b})", "fmin": "mn{s}({a}, {b})",
    "fmax": "mx{s}({a}, {b})",
}
assert set(_C_UNARY) | set(_C_BINARY) == set(ARITY) - {"var", "const"}

# Rows per block: one loop per output runs over a block's lanes, which the compiler turns into
# vector instructions (4, 8 and 16 measured alike on HalfCheetah's laws).
LANES = 8
_PRELUDE = """#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#define LANES %d
#ifdef MBRL_SYMBOLIC_MVEC
#define SIMD _Pragma("omp declare simd notinbranch")
#else
#define SIMD
#endif
#define STR2(x) #x
#define STR(x) STR2(x)
#define LIBM(name) __asm__(STR(__USER_LABEL_PREFIX__) #name)
""" % LANES
# Per precision W (suffix S): the libm aliases, and the operators that are not libm's.
_HELPERS = """{libm}
SIMD __attribute__((const)) {W} m_pow{S}({W}, {W}) LIBM(pow{S});
static inline {W} sq{S}({W} a) {{ return a * a; }}
static inline {W} aq{S}({W} a, {W} b) {{ return a / sqrt{S}(({W})1 + b * b); }}
static inline {W} unit{S}({W} a) {{ return a < ({W})-1 ? ({W})-1 : (a > ({W})1 ? ({W})1 : a); }}  /* NaN stays NaN */
/* fmin/fmax as torch's: a NaN argument gives the other one */
static inline {W} mn{S}({W} a, {W} b) {{ return (a < b || b != b) ? a : b; }}
static inline {W} mx{S}({W} a, {W} b) {{ return (a > b || b != b) ? a : b; }}
"""
# One function per row type T (of x and out), which is also the precision of the arithmetic, as on
# the torch path. Rows are first put in order of their member (a counting sort), then gathered
# LANES at a time into a block, input by input; the last block of a member is padded with copies of
# the block's first row, whose results are not written.
_FUNCTION = """
{members}
int64_t routed_{name}(const T *x, int64_t n, const int64_t *positions, const int64_t *members, int64_t n_routes,
                      const T *c, const double *low, const double *high, const double *fallback, T *out) {{
    int64_t bad = 0, start[{n_members} + 1] = {{0}}, fill[{n_members}];
    if (n_routes < 1 || n_routes > {n_members}) return -2;
    for (int64_t i = 0; i < n; i++) if (positions[i] < 0 || positions[i] >= n_routes) return -2;
    for (int k = 0; k < n_routes; k++) if (members[k] < 0 || members[k] >= {n_members}) return -2;
    int64_t *order = malloc(sizeof(int64_t) * (n > 0 ? n : 1));
    if (order == NULL) return -1;
    for (int64_t i = 0; i < n; i++) start[positions[i] + 1]++;
    for (int k = 0; k < {n_members}; k++) {{ start[k + 1] += start[k]; fill[k] = start[k]; }}
    for (int64_t i = 0; i < n; i++) order[fill[positions[i]]++] = i;
    T r[{n_in} * LANES], y[{n_out} * LANES];
    for (int k = 0; k < n_routes; k++) {{
        for (int64_t j = start[k]; j < start[k + 1]; j += LANES) {{
            int lanes = start[k + 1] - j < LANES ? (int)(start[k + 1] - j) : LANES;
            for (int l = 0; l < LANES; l++) {{
                const T *row = x + order[j + (l < lanes ? l : 0)] * {n_in};
                for (int v = 0; v < {n_in}; v++) r[v * LANES + l] = row[v];
            }}
            switch (members[k]) {{
{cases}
            }}
            for (int o = 0; o < {n_out}; o++) {{  /* the guard, on the block's lanes; padding is not counted */
                const T lo = (T)low[o], hi = (T)high[o], fb = (T)fallback[o];
                T *v = y + o * LANES;
                _Pragma("omp simd reduction(+:bad)") for (int l = 0; l < LANES; l++) {{
                    int ok = isfinite(v[l]) != 0;
                    bad += !ok & (l < lanes);
                    T w = ok ? v[l] : fb;
                    v[l] = w < lo ? lo : (w > hi ? hi : w);
                }}
            }}
            for (int l = 0; l < lanes; l++) {{
                T *row = out + order[j + l] * {n_out};
                for (int o = 0; o < {n_out}; o++) row[o] = y[o * LANES + l];
            }}
        }}
    }}
    free(order);
    return bad;
}}
"""


def c_source(members: Sequence[Sequence[Expression]]) -> str:
    """The C source of the routed, guarded evaluation of ``members[m][o]``."""
    n_in, n_out = members[0][0].n_inputs, len(members[0])
    source = _PRELUDE
    for name, ctype, suffix in (("f32", "float", "f"), ("f64", "double", "")):
        libm = "\n".join(f"SIMD __attribute__((const)) {ctype} m_{f}{suffix}({ctype}) LIBM({f}{suffix});"
                         for f in _LIBM_UNARY)
        functions = []
        for m, (row, starts) in enumerate(zip(members, constant_offsets(members))):
            body = "\n".join(f"    _Pragma(\"omp simd\") for (int l = 0; l < LANES; l++) y[{o} * LANES + l] = "
                             f"{_c_expression(expr, starts[o], suffix)};" for o, expr in enumerate(row))
            functions.append(f"static void member_{m}_{name}(const T *restrict r, const T *restrict c, "
                             f"T *restrict y) {{\n{body}\n}}")
        cases = "\n".join(f"            case {m}: member_{m}_{name}(r, c, y); break;" for m in range(len(members)))
        source += (f"#define T {ctype}\n" + _HELPERS.format(libm=libm, W=ctype, S=suffix)
                   + _FUNCTION.format(name=name, n_members=len(members), n_in=n_in, n_out=n_out,
                                      members="\n".join(functions), cases=cases) + "#undef T\n")
    return source


def _c_expression(expr: Expression, offset: int, suffix: str) -> str:
    """``expr`` as a C expression over lane ``l`` of the block ``r`` and the flat constants ``c``,
    its own constants starting at ``c[offset]``, with the functions of ``suffix``'s precision."""
    return expr.fold(var=lambda j: f"r[{j} * LANES + l]", const=lambda k, value: f"c[{offset + k}]",
                     unary=lambda op, a: _C_UNARY[op].format(a=a, s=suffix),
                     binary=lambda op, a, b: _C_BINARY[op].format(a=a, b=b, s=suffix))


def compiler() -> Optional[str]:
    """The C compiler the fast path uses: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the PATH."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _cache_dir() -> pathlib.Path:
    root = os.environ.get("MBRL_SYMBOLIC_CACHE") or os.path.join(tempfile.gettempdir(), f"mbrl_symbolic_{os.getuid()}")
    path = pathlib.Path(root)
    path.mkdir(parents=True, exist_ok=True)
    return path


# The compiler's flags and libraries, tried in turn. -march=native tunes the library to this CPU, so
# the host is part of its name, as are the flags. The first links glibc's vector math (libmvec;
# -z defs fails the link where one of its functions is missing); the second calls the scalar ones.
_FLAGS = ("-O3", "-march=native", "-fno-math-errno", "-fopenmp-simd", "-shared", "-fPIC")
BUILDS = ((_FLAGS + ("-DMBRL_SYMBOLIC_MVEC", "-Wl,-z,defs"), ("-lmvec", "-lm")), (_FLAGS, ("-lm",)))


def build(source: str) -> ctypes.CDLL:
    """Compiles ``source`` into a shared library (cached by its hash) and loads it.

    Raises:
        RuntimeError: when there is no C compiler or it fails.
    """
    cc = compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (set CC, or install cc/gcc/clang)")
    for flags, libraries in BUILDS:
        digest = hashlib.sha256((source + " ".join(flags + libraries) + sys.platform + platform.node() + platform.machine()
                                 ).encode()).hexdigest()[:24]
        library = _cache_dir() / f"members_{digest}.so"
        if library.exists():
            break
        src = library.with_suffix(f".{os.getpid()}.c")
        src.write_text(source)
        tmp = library.with_suffix(f".{os.getpid()}.so")
        done = subprocess.run([cc, *flags, "-o", str(tmp), str(src), *libraries], capture_output=True, text=True)
        src.unlink(missing_ok=True)
        if done.returncode == 0:
            os.replace(tmp, library)  # atomic: a concurrent process sees the whole library or none
            _prune(library.parent)
            break
        tmp.unlink(missing_ok=True)
    else:  # every build failed: the last one's error, the scalar build's
        raise RuntimeError(f"{cc} failed: {done.stderr.strip()[:500]}")
    lib = ctypes.CDLL(str(library))
    for name in ("routed_f32", "routed_f64"):
        fn = getattr(lib, name)
        fn.restype = ctypes.c_int64
        fn.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64] + \
            [ctypes.c_void_p] * 5
    return lib


def _prune(folder: pathlib.Path, keep: int = 256) -> None:
    """Keeps the ``keep`` most recently built libraries: every round with new expressions adds one."""
    libraries = sorted(folder.glob("members_*.so"), key=lambda p: p.stat().st_mtime)
    for old in libraries[:-keep]:
        old.unlink(missing_ok=True)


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
