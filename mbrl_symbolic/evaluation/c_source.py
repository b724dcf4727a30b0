"""The C source of the compiled planner path: every member's expressions, and the routing and the
guard around them, as one C function per row precision (``routed_f32`` for float rows, the
planner's, and ``routed_f64`` for double rows), doing its arithmetic in that precision as the
torch path does.

Rows go through a member's expressions ``LANES`` at a time, so the compiler vectorizes the
arithmetic and, where glibc's libmvec is there, the math functions (8 floats or 4 doubles per AVX2
instruction). The constants are an argument, so refitted constants need no new source.
"""
from typing import Sequence

from mbrl_symbolic.expression import ARITY, Expression

from .constants import constant_offsets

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
