"""Laws chosen on the rows beyond the fit (selection.holdout=shell), the errors inside and beyond
that every round reports, and the support box of each member's data."""
import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from conftest import TINY_OPERON
from mbrl_symbolic import ConfigError, SymbolicEnsemble
from mbrl_symbolic.evaluation import DataSupport
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.fitting import (FitSettings, OutputFit, canonical_rows, fit_output, fit_round, refit_constants,
                                   shell_split, values)
from mbrl_symbolic.fitting.candidates import choose, row_losses, squared_errors
from mbrl_symbolic.fitting.pooling import pool_output
from mbrl_symbolic.front import FrontEntry, select_from_front
from mbrl_symbolic.parsing import parse
from mbrl_symbolic.settings import SelectionConfig

SINDY_LINEAR = {"_target_": "mbrl_symbolic.regressors.SINDyRegressor", "degree": 1, "n_frequencies": 0}


def _bootstrap(x, y, members, seed=0):
    index = np.random.default_rng(seed).integers(0, len(x), (members, len(x)))
    return x[index], y[index]


def test_the_shell_is_the_rows_whose_observations_lie_farthest_from_the_centre():
    # Inputs [obs, act]: the action column is wide, but only the observation column defines the shell.
    obs = np.arange(20.0)[:, None]
    x = np.concatenate([obs, 100.0 * np.random.default_rng(0).uniform(-1, 1, (20, 1))], axis=1)
    y = obs ** 2
    data = [(x[:12], y[:12]), (x[8:], y[8:])]
    inner, (shell_x, shell_y) = shell_split(data, 0.2, inputs=1)
    assert sorted(shell_x[:, 0]) == [0.0, 1.0, 18.0, 19.0]
    assert np.array_equal(shell_y[:, 0], shell_x[:, 0] ** 2)
    assert sorted(inner[0][0][:, 0]) == list(range(2, 12)) and sorted(inner[1][0][:, 0]) == list(range(8, 18))
    assert shell_split(data, 0.1, inputs=1) is None  # 2 rows say nothing about a law


def test_the_shell_chooses_the_law_that_holds_beyond_the_data_more_often_than_out_of_bag_rows():
    # x' = x + 0.0094 x^3 + noise on x in [-3, 3]; the candidates are SINDy's line and the law
    # (suggested as a seed). A line fitted on the whole range is within noise of the law on the
    # out-of-bag rows, which lie in that range; a line fitted inside |x| < 2.4 is not, beyond it.
    # So one_se takes the line on out-of-bag rows. paired_se (the default) compares the two on the
    # same rows, where the cubic's small gain is consistent, and takes the law there too.
    rng = np.random.default_rng(0)
    x = np.stack([rng.uniform(-3, 3, 2000), rng.uniform(-1, 1, 2000)], axis=1)
    y = (x[:, 0] + 0.0094 * x[:, 0] ** 3 + rng.normal(0, 0.2, 2000))[:, None]
    index = rng.integers(0, 2000, (7, 2000))
    laws = {}
    for holdout, rule in (("out_of_bag", "one_se"), ("shell", "one_se"), ("out_of_bag", "paired_se")):
        model = SymbolicEnsemble(2, 1, "cpu", SINDY_LINEAR, ensemble_size=7,
                                 variables={"target_is_delta": False, "learned_rewards": False},
                                 priors={"seed_equations": {"obs_0": ["obs_0 + 0.0094*obs_0**3"]}},
                                 selection={"holdout": holdout, "rule": rule}, budget={"fit_time_limit": None})
        model.settings = replace(model.settings, pool=False)
        model.fit(x[index], y[index])
        laws[holdout, rule] = sum("**3" in str(model.equations(m)[0].rhs) for m in range(7))
        held_out = model.equation_report()["members"][0]["held_out"]["obs_0'"]
        assert held_out["inside"] > 0 and (held_out["beyond"] is None) == (holdout == "out_of_bag")
    assert laws["shell", "one_se"] >= 5 and laws["out_of_bag", "one_se"] <= 3, laws
    assert laws["out_of_bag", "paired_se"] >= 5, laws


def test_every_round_reports_errors_inside_and_beyond_the_fitted_rows(tmp_path, caplog):
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (120, 2))
    y = np.stack([x[:, 0] + 0.1 * x[:, 1], np.cos(x[:, 0])], axis=1)
    model = SymbolicEnsemble(2, 2, "cpu", TINY_OPERON, ensemble_size=2, selection={"holdout": "shell"})
    with caplog.at_level("INFO", logger="mbrl_symbolic.fitting.round"):
        model.fit(*_bootstrap(x, y, 2))
    assert "held-out NMSE inside / beyond the fitted rows" in caplog.text and "in the held-out shell" in caplog.text
    model.save(tmp_path)
    report = json.loads((tmp_path / "equations.json").read_text())
    for entry in report["members"]:
        for errors in entry["held_out"].values():
            assert np.isfinite(errors["inside"]) and np.isfinite(errors["beyond"])
    assert "held-out mean squared error of reward: " in (tmp_path / "equations.md").read_text()
    result = model.last_round
    assert np.shape(result.inside) == np.shape(result.beyond) == (2, 2)


@pytest.mark.parametrize("fraction", [0.0, 1.0, -0.1])
def test_a_shell_fraction_outside_zero_to_one_is_refused(fraction):
    with pytest.raises(ConfigError, match=r"shell_fraction must be a number in \(0, 1\)"):
        FitSettings(regressor=SINDY_LINEAR, shell_fraction=fraction)


def test_the_support_weight_is_one_on_the_data_and_falls_beyond_it_per_input_scale():
    inputs = [np.array([[0.0, 0.0], [1.0, 10.0], [2.0, 20.0]])]
    support = DataSupport.of(inputs, torch.device("cpu"))
    x = torch.tensor([[1.0, 5.0], [2.0, 20.0], [3.0, 20.0], [4.0, 20.0], [2.0, 30.0]], dtype=torch.float64)
    w = support.weight(0, x)[:, 0].numpy()
    assert w[0] == w[1] == 1.0  # inside the box, and on its edge
    assert 1 > w[2] > w[3] > 0
    np.testing.assert_allclose(w[2], np.exp(-0.5 * (1 / np.std([0, 1, 2])) ** 2))
    np.testing.assert_allclose(w[4], w[2], rtol=1e-3)  # 1.22 standard deviations of either input
    assert support.weight(0, x.float()).dtype == torch.float32


def test_pooling_gives_every_member_the_law_one_member_found():
    rng = np.random.default_rng(0)
    x = rng.uniform(-2, 2, (3, 100, 1))
    t = np.sin(1.5 * x[..., 0]) + 0.01 * rng.standard_normal((3, 100))
    line = Expression((("mul",), ("const", 0.8), ("var", 0)), 1)
    law = Expression((("mul",), ("const", 1.1), ("sin",), ("mul",), ("const", 1.4), ("var", 0)), 1)
    # Member 0's search found the law and chose it; the others' searches found a line only.
    fits = [OutputFit(law, [FrontEntry(line, 3), FrontEntry(law, 6)], math.nan)] + [
        OutputFit(line, [FrontEntry(line, 3)], math.nan) for _ in range(2)]
    own = [(x[m], t[m]) for m in range(3)]
    held_out = [(x[(m + 1) % 3], t[(m + 1) % 3]) for m in range(3)]
    taken = pool_output(fits, own, held_out, [None] * 3, FitSettings(regressor=None))
    assert taken == [1, 2]  # the round then refits their constants on their own rows
    for m, fit in enumerate(fits[1:], start=1):
        assert fit.expression == law and fit.front[-1].expression == law
        expected = np.mean((1.1 * np.sin(1.4 * held_out[m][0][:, 0]) - held_out[m][1]) ** 2)
        np.testing.assert_allclose([fit.error, fit.inside], expected)
        assert math.isnan(fit.beyond)


@pytest.mark.parametrize("rule, chosen", [("one_se", "drift"), ("paired_se", "law")])
def test_paired_se_keeps_a_term_that_a_joint_limit_in_the_shell_hides(rule, chosen):
    # A cart's velocity, v' = v + 0.3 u + 0.3 theta, except against the rail (|x| > 0.85), where the
    # force pushes it into the rail and it stays at 0. Neither candidate knows the rail, and with the
    # pole upright there both miss it alike; only the law has the theta term.
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (2, 60, 4))  # position, velocity, theta, force
    rail = np.abs(x[..., 0]) > 0.85
    x[..., 1:3][rail] = 0.0
    x[..., 3][rail] = 3.0 * np.sign(x[..., 0][rail])
    t = np.where(rail, 0.0, x[..., 1] + 0.3 * x[..., 3] + 0.3 * x[..., 2])
    drift = Expression((("add",), ("var", 1), ("mul",), ("const", 0.3), ("var", 3)), 4)
    law = Expression((("add",), ("add",), ("var", 1), ("mul",), ("const", 0.3), ("var", 3),
                      ("mul",), ("const", 0.3), ("var", 2)), 4)
    search = OutputFit(law, [FrontEntry(drift, 5), FrontEntry(law, 9)], math.nan)  # a shared search
    fits = [OutputFit(drift, [], math.nan) for _ in range(2)]
    pool_output(fits, [(x[0], t[0])] * 2, [(x[1], t[1])] * 2, [(x[0], t[0])] * 2,
                FitSettings(regressor=None, selection=SelectionConfig(rule=rule)), searched=[search])
    assert rail[1].sum() >= 5
    assert all(fit.expression == {"drift": drift, "law": law}[chosen] for fit in fits)


def test_paired_se_keeps_the_exact_law_over_a_smooth_bend_toward_a_clip_that_no_candidate_writes():
    # Pendulum's velocity: v' - v = 0.75 s + 0.15 u, clipped on the rows of large s (13 of 72). The
    # exact law is off there only; a cubic in s without the torque bends toward the clip and is off
    # on every row, with the lower mean squared error. Huber's losses weigh the clip's rows as
    # their distance, and the exact law wins.
    rng = np.random.default_rng(0)
    x = np.column_stack([rng.uniform(-1, 1, 72), rng.uniform(-2, 2, 72)])
    law = 0.75 * x[:, 0] + 0.15 * x[:, 1]
    clip = x[:, 0] > 0.65
    t = np.where(clip, law - 0.8, law)
    powers = np.column_stack([x[:, 0] ** k for k in range(4)])
    c = np.linalg.lstsq(powers, t, rcond=None)[0]
    exact = parse("0.75*s + 0.15*u", ["s", "u"])
    bend = parse(f"{c[0]} + s*({c[1]} + s*({c[2]} + s*{c[3]}))", ["s", "u"])
    errors = squared_errors([FrontEntry(exact, 7), FrontEntry(bend, 15)], (x, t))
    front = [FrontEntry.scored(exact, 7, errors[0]), FrontEntry.scored(bend, 15, errors[1])]
    assert clip.sum() >= 10 and errors[1].mean() < errors[0].mean() / 2
    assert choose(front, "best", x, (x, t)).expression is bend
    assert select_from_front(front, "paired_se", errors) == 1  # on the squares
    assert choose(front, "paired_se", x, (x, t)).expression is exact
    assert choose(front, "paired_se", x, (x, t), errors).expression is exact  # pooling's path
    # Without the clip the losses are the squares' halves: the threshold is the floor's.
    plain = row_losses(squared_errors(front, (x, law)), law)
    np.testing.assert_allclose(plain[0], squared_errors(front, (x, law))[0] / 2)


def test_a_round_refits_every_chosen_law_on_all_the_members_rows_after_pooling():
    rng = np.random.default_rng(0)
    x = rng.uniform(-2, 2, (300, 2))
    y = (np.sin(1.5 * x[:, 0]) + 0.3 * x[:, 1] + 0.05 * rng.standard_normal(300))[:, None]
    index = rng.integers(0, 300, (3, 300))
    data = [canonical_rows(x[i], y[i]) for i in index]
    seeds = ((parse("sin(1.4*x) + 0.2*u", ["x", "u"]),),)
    result = fit_round(data, FitSettings(regressor=SINDY_LINEAR, observations=1,
                                         seeds=seeds), seed=0, round_index=0)
    for m, (x_m, y_m) in enumerate(data):
        law = result.members[m][0]
        assert any(node == ("sin",) for node in law.nodes)
        # Its constants are the refit's on all the member's rows, the shell's included.
        np.testing.assert_allclose(refit_constants(law, x_m, y_m[:, 0]).constants, law.constants, rtol=1e-6)
        assert 0 < result.beyond[m][0] < 0.01  # the law's error on the shell before that refit


class LawAndLocalFit:
    """A regressor for the test below: its front is the toy reward's law with the envelope's rate
    off (0.2 for 1/3), as a search with few local-search steps leaves it, and a local fit with a
    quadratic envelope; each one's linear constants are least squares on the rows it is given."""

    def __init__(self, random_state=None):
        self.random_state = random_state

    def fit(self, X, y, eval_set=None):
        z = X[:, 0]
        forms = {"cos(6.283*z)*exp(0.2*abs(z))": [np.cos(6.283 * z) * np.exp(0.2 * np.abs(z))],
                 "cos(6.283*z)*({}+{}*abs(z)+{}*z**2)": [np.cos(6.283 * z) * p for p in (1, np.abs(z), z**2)]}
        self.front_ = []
        for form, columns in forms.items():
            coef = np.linalg.lstsq(np.stack(columns + [np.ones_like(z)], axis=1), y, rcond=None)[0]
            text = (f"{coef[0]}*{form}" if len(columns) == 1 else form.format(*coef[:-1])) + f" + {coef[-1]}"
            self.front_.append(FrontEntry(parse(text, ["z"]), 0))
        self.expression_ = self.front_[-1].expression
        return self


@pytest.mark.parametrize("refit, law", [(False, False), (True, True)])
def test_candidates_are_judged_with_refitted_constants(refit, law):
    # r = cos(2 pi s) exp(|s| / 3), fitted on |s| < 1.73 and judged on 1.8 < |s| < 2.6. With the
    # search's constants the law loses to the local fit beyond the data; refitted, it is exact there.
    rng = np.random.default_rng(0)
    s = rng.uniform(-1, 1, 400)
    s = (s - s.mean()) / s.std()  # the search's standardised inputs are then s itself
    far = rng.uniform(1.8, 2.6, 100) * rng.choice([-1, 1], 100)
    reward = lambda v: np.cos(2 * np.pi * v) * np.exp(np.abs(v) / 3)  # noqa: E731
    settings = FitSettings(regressor={"_target_": "test_extrapolation.LawAndLocalFit"}, refit_candidates=refit)
    fit = fit_output(s[:, None], reward(s), settings, 0, held_out=(far[:, None], reward(far)))
    assert (not any(node == ("exp",) for node in fit.expression.nodes)) == (not law)
    assert (fit.error < 1e-12) == law, fit.error


def test_rows_at_a_rail_do_not_pull_a_laws_constants_off_the_rows_it_describes():
    # A cart (position, force) that moves freely, x' = x + 0.1 u, except at its rail, where x' = 1.
    # The rail's rows lie in the shell, so the search finds the free law on the rest; the round's
    # refit on all rows then must not trade the free rows' error for the rail's.
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-1, 0.9, (380, 2)), rng.uniform([0.97, 0.2], [1.0, 1.0], (20, 2))])
    y = np.where(np.arange(400) < 380, x[:, 0] + 0.1 * x[:, 1], 1.0)[:, None]
    index = rng.integers(0, 400, (3, 400))
    data = [canonical_rows(x[i], y[i]) for i in index]
    result = fit_round(data, FitSettings(regressor=SINDY_LINEAR, observations=1),
                       seed=0, round_index=0)
    free = x[:380], y[:380, 0]
    variance = float(np.var(free[1]))
    squares = np.linalg.lstsq(np.c_[x, np.ones(400)], y[:, 0], rcond=None)[0]  # the same law by least squares
    assert np.mean((np.c_[free[0], np.ones(380)] @ squares - free[1]) ** 2) > 1e-5 * variance
    for m in range(3):
        law = result.members[m][0]
        assert np.mean((values(law, free[0]) - free[1]) ** 2) < 1e-7 * variance, law


def test_the_round_names_the_outputs_whose_laws_leave_a_rail_undescribed(caplog):
    # A cart, x' = x + 0.3 u, against its rail at x = 1 in 10 of 400 rows; its velocity, smooth.
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform([-1, -1], [0.7, 1], (390, 2)), rng.uniform([0.97, 0.5], [1.0, 3.0], (10, 2))])
    y = np.stack([np.minimum(x[:, 0] + 0.3 * x[:, 1], 1.0), 0.5 * x[:, 1]], axis=1)
    data = [canonical_rows(x[i], y[i]) for i in rng.integers(0, 400, (3, 400))]
    with caplog.at_level("INFO"):
        fit_round(data, FitSettings(regressor=SINDY_LINEAR), seed=0, round_index=0,
                  names=["x", "v"])
    assert "laws that leave rows they do not describe (a kink they lack, e.g. a joint limit or a contact; " \
           "selection.alternative_symbols=div,exp,log,fmin,fmax searches for one): x in 3 of 3 members (" in caplog.text
    assert "; v in" not in caplog.text


def test_where_the_hinges_are_searched_the_log_does_not_suggest_them(caplog):
    # The rail of the test above, which a tiny search with the hinges in the regressor's own symbols
    # does not write down: the line says they were searched instead of suggesting them.
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform([-1, -1], [0.7, 1], (390, 2)), rng.uniform([0.97, 0.5], [1.0, 3.0], (10, 2))])
    y = np.minimum(x[:, :1] + 0.3 * x[:, 1:], 1.0)
    data = [canonical_rows(x[i], y[i]) for i in rng.integers(0, 400, (2, 400))]
    hinges = dict(TINY_OPERON, allowed_symbols=TINY_OPERON["allowed_symbols"] + ",fmin,fmax", max_evaluations=500)
    with caplog.at_level("INFO"):
        fit_round(data, FitSettings(regressor=hinges), seed=0, round_index=0, names=["x"])
    assert "(a kink they lack, e.g. a joint limit or a contact; fmin,fmax are searched and found none that holds): " \
           "x in " in caplog.text
    assert "searches for one" not in caplog.text


def test_a_candidate_that_is_not_finite_on_the_rows_it_was_chosen_from_is_passed_over():
    from mbrl_symbolic.fitting.candidates import choose

    x = np.linspace(-2, 2, 41)[:, None]
    rooted = FrontEntry(parse("sqrt(obs_0) + 1", ["obs_0"]), 3, 0.0, 0.0)  # NaN on the rows below 0
    linear = FrontEntry(parse("0.5*obs_0 + 1", ["obs_0"]), 5, 1.0, 0.1)
    with np.errstate(invalid="ignore"):
        assert choose([rooted, linear], "best", x) is linear
        assert choose([rooted], "best", x) is None  # none finite: none is chosen (the search then takes the mean)
