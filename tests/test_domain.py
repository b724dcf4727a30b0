"""Laws beyond mechanics: the rational, exponential and logarithmic operators the searches take by
default (selection.alternative_symbols), the interval-bound guard that keeps a law defined around
the data (mbrl_symbolic.fitting.domain), and the textbook form equations.md shows."""
import logging

import numpy as np
import omegaconf
import pytest
import sympy

from conftest import TINY_OPERON
from mbrl_symbolic.algebra import to_sympy
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.fitting import FitSettings, compact, fault, fit_output, refit_constants, region, reuse, values
from mbrl_symbolic.fitting.candidates import choose
from mbrl_symbolic.fitting.domain import saturated_quotients
from mbrl_symbolic.fitting.output import refit_law, with_divisions
from mbrl_symbolic.front import FrontEntry
from mbrl_symbolic.parsing import parse

S = sympy.Symbol("s", real=True)


def _law(text: str, names=("s",)) -> Expression:
    return parse(text, list(names))


def test_the_region_keeps_each_input_to_the_sign_it_has_in_all_the_data():
    rows = np.array([[0.0, 1.0, -5.0, -1.0], [10.0, 9.0, -1.0, 3.0]])
    low, high = region(rows)
    np.testing.assert_allclose(high, [15.0, 13.0, -1.0 / 5 ** 0.5, 5.0])
    assert low[0] == 0.0  # non-negative stays non-negative
    assert 0 < low[1] < 1.0 and np.isclose(low[1], 1.0 / 9 ** 0.5)  # positive stays positive, widened on a log scale
    assert np.isclose(low[2], -7.0) and np.isclose(low[3], -3.0)  # mixed signs: the plain margin


@pytest.mark.parametrize("law, refused", [
    ("s / (2 + s)", False),  # its pole at -2 lies where a concentration never goes
    ("s / (s - 12)", True),  # at 12: beyond the data (up to 10), inside the margin (up to 15)
    ("s / (s - 20)", False),  # beyond the margin
    ("s / (s ** 2 - 2 * s + 2)", False),  # never zero, though one interval over the region says it may be
    ("log(s)", True),  # s reaches 0 in the data
    ("log(s + 1)", False),
    ("sqrt(s - 1)", True),
    ("exp(s)", False),
    ("exp(4 * s)", True),  # exp(60) there: past what the planner's float32 holds with room to spare
    ("sin(s) / (1.5 + cos(s))", False),
    ("sin(s) / (0.5 + cos(s))", True),
    ("s ** 2.5", False),
    ("s ** (-0.5)", True),
])
def test_a_law_is_refused_exactly_where_it_can_fault_around_the_data(law, refused):
    rows = np.linspace(0.0, 10.0, 50)[:, None]
    assert fault(_law(law), region(rows)) is refused


def test_a_pole_outside_the_region_is_accepted_and_one_inside_is_refused_in_several_inputs():
    rows = np.random.default_rng(0).uniform(-1, 1, (200, 3))  # the region is [-2, 2] in each input
    names = ("a", "b", "c")
    assert not fault(_law("a / (b - 2.5)", names), region(rows))
    assert fault(_law("a / (b - 1.5)", names), region(rows))
    assert fault(_law("a * c / (1.3 - cos(c) * b)", names), region(rows))  # b = 2, c = 0 makes it vanish
    assert not fault(_law("a / (b * b + c * c + 0.01)", names), region(rows))


@pytest.mark.parametrize("seed", range(5))
def test_interval_bounds_enclose_every_value_in_the_region(seed):
    # If the bounds ever underestimated, a law with a pole could pass: check them against samples.
    from mbrl_symbolic.fitting.domain import _bounds

    rng = np.random.default_rng(seed)
    laws = ["exp(-a) * sin(3 * b) + a * b / (1 + a ** 2)", "log(1 + a ** 2) - cos(a - b) * b ** 3",
            "sqrt(abs(a)) * tanh(b) - atan(a * b)", "aq(a, b) * cosh(b) + max(a, b) - min(a, -b)"]
    low, high = rng.uniform(-3, 0, 2), rng.uniform(0.1, 3, 2)
    points = rng.uniform(low, high, (5000, 2))
    for text in laws:
        law = _law(text, ("a", "b"))
        lo, hi, bad = _bounds(law, low[None], high[None])
        assert not bad[0]
        v = values(law, points)
        assert lo[0] - 1e-9 <= v.min() and v.max() <= hi[0] + 1e-9, text


def _front(texts, x, t, xv, tv):
    return [FrontEntry.scored(_law(text), len(_law(text).nodes), (values(_law(text), xv) - tv) ** 2) for text in texts]


def test_a_log_of_non_positive_rows_is_refused_cleanly_and_the_next_candidate_chosen():
    x = np.linspace(-1.0, 4.0, 60)[:, None]
    t = np.log(np.abs(x[:, 0]) + 1.0)
    front = _front(["log(s + 1)", "log(abs(s) + 1)"], x, t, x, t)  # the first is NaN at s = -1
    with np.errstate(all="ignore"):
        chosen = choose(front, "paired_se", x)
    assert chosen.expression == _law("log(abs(s) + 1)")
    with np.errstate(all="ignore"):  # every candidate refused: nothing is chosen, and the search takes the mean
        assert choose(_front(["log(s)"], x, t, x, t), "best", x) is None


def test_a_search_whose_candidates_all_fault_takes_the_mean_and_says_so(caplog, monkeypatch):
    from mbrl_symbolic.fitting import output

    x = np.linspace(-1.0, 4.0, 60)[:, None]
    t = np.log(np.abs(x[:, 0]) + 1.0)
    settings = FitSettings(regressor=omegaconf.OmegaConf.create(TINY_OPERON))

    class OnlyLogs:
        front_ = [FrontEntry(_law("log(s + 1.5)"), 5), FrontEntry(_law("log(s)"), 2)]

    monkeypatch.setattr(output, "_run_search", lambda *a, **k: (OnlyLogs(), lambda e: e, False))
    with caplog.at_level(logging.WARNING), np.errstate(all="ignore"):
        fit = fit_output(x, t, settings, 0, None, (x[::3], t[::3]))
    assert fit.expression == Expression.constant(float(t.mean()), 1)
    assert "no candidate of 2 is finite and defined around the rows" in caplog.text
    assert np.isfinite(values(fit.expression, x)).all()


def test_a_refit_that_moves_a_pole_into_the_region_is_not_taken():
    x = np.linspace(0.0, 1.0, 40)[:, None]
    t = 1.0 / (1.3 - x[:, 0])  # a pole at 1.3: inside the region (up to 1.5); the data ask for it
    start = _law("1 / (2 - s)")  # defined on the region, and a poorer fit
    assert not fault(start, region(x)) and fault(_law("1 / (1.3 - s)"), region(x))
    refitted = refit_constants(start, x, t)
    assert refitted == start


def test_a_kept_law_whose_pole_the_new_rows_reach_is_searched_anew():
    law = _law("s / (s - 3)")
    old = np.linspace(-2.0, 0.0, 40)[:, None]  # its region reaches 1: the pole at 3 is outside
    new = np.linspace(-2.0, 2.0, 40)[:, None]  # now it reaches 4
    assert reuse(law, 1e-3, old, values(law, old), (old, values(law, old)), 1.0) is not None
    assert reuse(law, 1e-3, new[:30], values(law, new[:30]), (new[30:], values(law, new[30:])), 1.0) is None


def _textbook(expr: Expression) -> sympy.Expr:
    return to_sympy(expr, [S]).xreplace({n: sympy.Float(float(f"{float(n):.3g}")) for n in
                                         to_sympy(expr, [S]).atoms(sympy.Float)})


def test_a_rational_law_is_shown_as_a_textbook_writes_it():
    rows = np.random.default_rng(0).uniform(0.2, 5.0, (120, 1))
    # The law as a search writes it over standardised inputs: -2.75 (2.57 - 0.92 s) / (7.57 s + 6.06) + 1.17.
    search_form = _law("-2.74925267576023 * (2.56905687379736 - 0.920563833167384 * s) / "
                       "(7.57306379154236 * s + 6.05845103322045) + 1.16580730719932")
    shown = compact(search_form, rows, scale=0.3)
    assert sympy.simplify(_textbook(shown) - 1.5 * S / (S + 0.8)) == 0
    assert len(shown.nodes) == len(_law("1.5 * s / (s + 0.8)").nodes)
    np.testing.assert_allclose(values(shown, rows), values(search_form, rows), rtol=1e-9)


def test_a_divisor_is_shown_with_leading_coefficient_one():
    rows = np.random.default_rng(0).uniform(0.2, 5.0, (120, 2))
    law = _law("x * y / (47.2 * x + 37.8) + sin(y) / (2 + 3 * cos(y))", ("x", "y"))
    x, y = sympy.symbols("x0 x1", real=True)
    shown = to_sympy(compact(law, rows, scale=1.0), [x, y])
    divisors = [d.base for d in sympy.preorder_traversal(shown) if d.is_Pow and d.exp == -1]
    assert sorted(map(str, divisors)) == ["cos(x1) + 0.666666666666667", "x0 + 0.800847457627119"], shown
    np.testing.assert_allclose(values(compact(law, rows, 1.0), rows), values(law, rows), rtol=1e-12)


def test_an_analytic_quotient_that_stands_in_for_a_division_is_written_as_one():
    # A search writes 1.5 s / (s + 0.8) as aq(c s, d (s + 0.8)) with a large d: a division to
    # 1 / (2 d^2) on the data, which prints as neither and must not be shown so.
    rows = np.random.default_rng(2).uniform(0.2, 5.0, (200, 1))
    truth = 1.5 * rows[:, 0] / (rows[:, 0] + 0.8)
    stand_in = _law("aq(721.0 * s, 481.0 * (s + 0.8)) + 0.001", ("s",))
    where = region(rows)
    divided = saturated_quotients(stand_in, where)
    assert "aq" not in {n[0] for n in divided.nodes} and "div" in {n[0] for n in divided.nodes}
    np.testing.assert_allclose(values(divided, rows), values(stand_in, rows), rtol=1e-5)
    flipped = _law("aq(-721.0 * s, -481.0 * (s + 0.8))", ("s",))  # a negative divisor keeps its sign
    np.testing.assert_allclose(values(saturated_quotients(flipped, where), rows), values(flipped, rows), rtol=1e-5)
    shown = with_divisions(stand_in, rows, truth, where)
    assert sympy.simplify(_textbook(shown) - 1.5 * S / (S + 0.8)) == 0, to_sympy(shown, [S])
    # An aq whose divisor can come near zero in the region stays one.
    near = _law("aq(s, 4.0 * s - 2.0)", ("s",))
    assert saturated_quotients(near, where) is near
    # Where the rows tell the aq from a division, it stays: s / sqrt(1 + 2500 s^2) is not 0.02.
    resolved = _law("aq(s, 50.0 * s)", ("s",))
    on = np.random.default_rng(3).uniform(1.0, 5.0, (200, 1))
    assert saturated_quotients(resolved, region(on)) is not resolved
    assert with_divisions(resolved, on, values(resolved, on), region(on)) is resolved


def test_a_refit_that_saturates_a_divisor_is_written_as_the_division():
    # chemostat: the search's constants leave aq(c s, d (s + 0.8))'s divisor short of saturation,
    # so it is no division yet; the refit drives d up until it is one, and the law the round keeps
    # must then read as the division.
    rows = np.linspace(0.05, 3.0, 200)[:, None]
    truth = 1.5 * rows[:, 0] / (rows[:, 0] + 0.8)
    short = _law("aq(2.67 * s, 2.0 * (s + 0.8))", ("s",))
    assert with_divisions(short, rows, truth, region(rows)) is short
    law = refit_law(short, rows, truth)
    assert "aq" not in {n[0] for n in law.nodes}
    assert sympy.simplify(_textbook(law) - 1.5 * S / (S + 0.8)) == 0, to_sympy(law, [S])


def test_the_default_search_finds_a_saturating_rate_exactly():
    # Michaelis-Menten's rate, V s / (K + s), on s in [0.2, 5]: with the default operators (div
    # among them) a small search writes it exactly, and it holds far beyond the data.
    rng = np.random.default_rng(1)
    x, xv = rng.uniform(0.2, 5.0, (150, 1)), rng.uniform(0.2, 5.0, (50, 1))
    law = lambda s: 1.5 * s / (0.8 + s)  # noqa: E731
    regressor = {**TINY_OPERON, "population_size": 300, "max_evaluations": 60_000, "objectives": ["r2", "length"],
                 "generations": 1000}
    settings = FitSettings(regressor=omegaconf.OmegaConf.create(regressor))
    symbols = settings.operator_sets()[-1]
    assert {"div", "exp", "log"} <= set(symbols.split(","))
    found = [fit_output(x, law(x[:, 0]), settings, seed, None, (xv, law(xv[:, 0])), symbols=symbols).expression
             for seed in range(5)]
    far = np.array([[20.0], [100.0]])
    exact = [e for e in found if sympy.simplify(_textbook(e) - 1.5 * S / (S + 0.8)) == 0]
    assert exact, [str(to_sympy(e, [S])) for e in found]
    np.testing.assert_allclose(values(exact[0], far), law(far[:, 0]), rtol=1e-3)
