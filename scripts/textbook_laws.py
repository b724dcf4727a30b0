"""Laws that read as the textbook writes them: does the model print a system's own rational,
exponential or logarithmic law where its data ask for it?

The one-step map that new_initial_conditions.py fits is an RK4 flow map, which has no closed form,
so the ODE's right-hand side is the law to compare with. For each textbook system of
scripts/_systems.py whose law is rational, exponential or logarithmic, and each seed: the
trajectory of new_initial_conditions.py (`measure.steps` steps under MBRL-lib's RandomAgent from
the training start), with each transition's next state replaced by ``s + f(s, u)``, so that the
model's delta target is the ODE's right-hand side at the visited states; one PETS training round
on it with the shipped defaults; then, per output whose true law divides by the state or holds an
``exp`` or a ``log`` (:func:`beyond_mechanics`), the best elite's law, in full, and the
textbook's. The summary compares them: equal when, written alike and with their constants rounded
to 3 significant digits, sympy reduces their difference to 0 (:func:`same_law`). The summary
(`textbook_laws_summary.md`) gives per system and output the seeds where the printed law equals
the textbook's, and the total.

    .venv/bin/python scripts/textbook_laws.py -m measure.system=$(.venv/bin/python scripts/_systems.py beyond) \
        seed=0,1,2

Settings: scripts/conf/textbook_laws.yaml; rows and the summary go to `measure.out`.
"""
import pathlib
from typing import Dict, List

import mbrl.util
import numpy as np
import sympy

import _common
import _sweep
import _systems
from mbrl_symbolic.algebra import to_sympy


def textbook_law(system: _systems.System, n: int) -> List[sympy.Expr]:
    """``system.f`` over symbols ``x0..x{n-1}`` and the action ``a``, written by sympy: the
    module's numpy functions are swapped for sympy's while it is called."""
    names = {"exp": sympy.exp, "log": sympy.log, "sin": sympy.sin, "cos": sympy.cos, "cbrt": sympy.cbrt,
             "np": type("np", (), {"array": staticmethod(list)})}
    saved = {k: vars(_systems)[k] for k in names}
    vars(_systems).update(names)
    try:
        s = sympy.symbols(f"x0:{n}", real=True)
        return [sympy.sympify(e) for e in system.f(s, system.forcing * sympy.Symbol("a", real=True))]
    finally:
        vars(_systems).update(saved)


def rounded(e: sympy.Expr, digits: int = 3) -> sympy.Expr:
    """``e`` with every number rounded to ``digits`` significant digits, as an exact rational
    (``10.0`` and ``10`` are then one number, and sums cancel exactly), and a constant or
    polynomial term whose coefficient is below the last of those digits of its sum's largest
    dropped (``x + 1.2e-6`` and ``x + 1.2e-6 y`` are ``x`` at 3 digits)."""
    e = e.xreplace({c: sympy.Rational(f"{float(c):.{digits}g}") for c in e.atoms(sympy.Number) if not c.is_Integer})
    symbols = sorted(e.free_symbols, key=str)

    def trim(add: sympy.Expr) -> sympy.Expr:
        scale = max(abs(term.as_coeff_Mul()[0]) for term in add.args)
        return sympy.Add(*[t for t in add.args if not (t.is_polynomial(*symbols)
                                                       and abs(t.as_coeff_Mul()[0]) < scale * sympy.Rational(5, 10 ** (digits + 1)))])

    return e.replace(lambda n: n.is_Add, trim)


def parsed(text: str) -> sympy.Expr:
    """A law as a row writes it, over real symbols."""
    return sympy.parse_expr(text, local_dict={str(v): sympy.Symbol(str(v), real=True)
                                              for v in sympy.sympify(text).free_symbols})


def canonical(e: sympy.Expr) -> sympy.Expr:
    """``e`` with logarithms expanded and each ``exp`` written one way: a rational argument over a
    denominator with leading coefficient 1, else ``exp(c) exp(rest)`` with the constant term out."""

    def exp_form(node: sympy.Expr) -> sympy.Expr:
        num, den = sympy.fraction(sympy.cancel(sympy.together(node.args[0])))
        if not den.is_number:
            try:
                lead = sympy.Poly(den, *sorted(den.free_symbols, key=str)).LC()
            except sympy.PolynomialError:  # not a rational argument: no textbook law writes it so
                return node
            return sympy.exp(sympy.expand(num / lead) / sympy.expand(den / lead))
        const, rest = sympy.expand(num / den).as_independent(*node.free_symbols, as_Add=True)
        return sympy.Float(float(sympy.exp(const))) * sympy.exp(rest)

    return sympy.expand_log(e, force=True).replace(lambda n: isinstance(n, sympy.exp), exp_form)


def normal(e: sympy.Expr) -> sympy.Expr:
    """A rational function of its symbols as one fraction of expanded polynomials whose
    denominator's leading coefficient is 1 (``x / (2 x + 1.6)`` and ``0.5 - 0.4 / (x + 0.8)`` are
    both ``0.5 x / (x + 0.8)``); any other law as it is."""
    symbols = sorted(e.free_symbols, key=str)
    if not symbols or not e.is_rational_function(*symbols):
        return e
    num, den = sympy.fraction(sympy.cancel(sympy.together(e)))
    lead = sympy.Poly(den, *symbols).LC()
    return sympy.expand(num / lead) / sympy.expand(den / lead)


def same_law(a: sympy.Expr, b: sympy.Expr) -> bool:
    """Whether ``a`` and ``b`` are one law once written alike (:func:`canonical`, :func:`normal`)
    with their constants rounded to 3 significant digits: their difference simplifies to 0. Laws
    whose values differ by more than 1 % at a few positive points are told apart without sympy's
    simplification, which can take minutes on a long stand-in."""
    a, b = rounded(normal(canonical(a))), rounded(normal(canonical(b)))
    symbols = sorted(a.free_symbols | b.free_symbols, key=str)
    f, g = (sympy.lambdify(symbols, e, "numpy") for e in (a, b))
    with np.errstate(all="ignore"):
        for point in np.random.default_rng(0).uniform(0.5, 2.0, (8, len(symbols))):
            u, v = complex(f(*point)), complex(g(*point))
            if np.isfinite(u) and np.isfinite(v) and abs(u - v) > 1e-2 * max(abs(u), abs(v), 1e-12):
                return False
    return sympy.simplify(a - b) == 0


def beyond_mechanics(e: sympy.Expr) -> bool:
    """Whether ``e`` divides by a function of the state, or holds an ``exp`` or ``log``: the laws
    this measurement is about (a glider's ``-sin(x1) - 0.2 x0^2`` is not one, though it is no polynomial)."""
    return any(isinstance(n, (sympy.exp, sympy.log)) or (n.is_Pow and n.exp.is_negative and not n.base.is_number)
               for n in sympy.preorder_traversal(e))


def measure(cfg) -> List[dict]:
    m, seed = cfg.measure, cfg.seed
    system = _systems.SYSTEMS[m.system]
    env, _, _, buffer = _common.random_data(cfg, m.steps, seed)
    data = buffer.get_all()
    rates = mbrl.util.ReplayBuffer(len(data), data.obs.shape[1:], data.act.shape[1:],
                                   obs_type=data.obs.dtype, action_type=data.act.dtype, reward_type=np.float32,
                                   rng=np.random.default_rng(seed))  # the members' bootstraps, as _common seeds them
    for s, a in zip(data.obs, data.act):
        u = system.forcing * float(np.clip(a[0], -1, 1))
        rates.add(s, a, s + system.f(s.astype(np.float64), u).astype(s.dtype), 0.0, False, False)
    model = _common.build_model(cfg, env)
    _common.train_round(cfg, model, _common.build_trainer(cfg, model), rates)
    ens, n = model.model, data.obs.shape[1]
    symbols = [*sympy.symbols(f"x0:{n}", real=True), sympy.Symbol("a", real=True)]
    best = ens.expressions()[ens.elite_models[0]]
    rows = []
    for o, truth in enumerate(textbook_law(system, n)):
        if not beyond_mechanics(truth):
            continue  # a polynomial or trigonometric output is the smooth set's, not this measurement's
        rows.append({"system": m.system, "law": system.law, "seed": seed, "output": f"x{o}",
                     "textbook": str(truth.evalf(3)), "printed": str(to_sympy(best[o], symbols))})
    return rows


def summarise(rows: List[Dict], out: pathlib.Path) -> None:
    """``textbook_laws_summary.md``: per system and output, the seeds whose printed law equals the
    textbook's (:func:`same_law` on the rows' 3-digit laws), the textbook's law, and one printed
    law that differs; then the total."""
    rows = [dict(r, equal=same_law(parsed(r["printed"]), parsed(r["textbook"]))) for r in rows
            if beyond_mechanics(parsed(r["textbook"]))]
    table = []
    for key in sorted({(r["system"], r["output"]) for r in rows}):
        sel = sorted((r for r in rows if (r["system"], r["output"]) == key), key=lambda r: r["seed"])
        miss = next((str(parsed(r["printed"]).evalf(3)) for r in sel if not r["equal"]), "")
        table.append([key[0], key[1], sel[0]["law"], f"{sum(r['equal'] for r in sel)}/{len(sel)}",
                      f"`{sel[0]['textbook']}`", f"`{miss}`" if miss else ""])
    most = sum(int(row[3].split("/")[0]) * 2 > int(row[3].split("/")[1]) for row in table)
    table.append(["all", f"{len(table)} outputs", "", f"{sum(r['equal'] for r in rows)}/{len(rows)}",
                  f"equal in most seeds: {most} of {len(table)} outputs", ""])
    header = ["system", "output", "law", "seeds printing the textbook's law", "textbook (3 digits)",
              "a printed law that differs"]
    text = _common.markdown_table(header, table)
    (out / "textbook_laws_summary.md").write_text(text)
    print(text)


if __name__ == "__main__":
    _sweep.main("textbook_laws", measure)
