"""Each output's operator set chosen on held-out rows (selection.alternative_symbols): every other
search adds the hinge operators, and the pooled choice on the shell keeps them only where the data
have a kink."""
import numpy as np
import pytest
from omegaconf import OmegaConf

from conftest import TINY_OPERON
from mbrl_symbolic import ConfigError, SymbolicEnsemble
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.fitting import FitSettings, canonical_rows, fit_round, undescribed_fraction
from mbrl_symbolic.settings import SelectionConfig

HINGES = {"fmin", "fmax"}
SMOOTH = "add,sub,mul,aq,constant,variable,sin,cos"


def _round(law, caplog, alternate=True):
    rng = np.random.default_rng(0)
    x = rng.uniform(-2, 2, (300, 1))
    y = law(x[:, 0])[:, None] + 1e-3 * rng.standard_normal((300, 1))
    data = [canonical_rows(x[i], y[i]) for i in rng.integers(0, 300, (3, 300))]
    settings = FitSettings(regressor=OmegaConf.create({**TINY_OPERON, "n_threads": 1, "generations": 60,
                                                       "max_evaluations": 20000}),
                           selection=SelectionConfig(alternative_symbols="fmin,fmax" if alternate else None))
    with caplog.at_level("INFO"):
        result = fit_round(data, settings, seed=0, round_index=0, names=["y"])
    return [any(n[0] in HINGES for n in row[0].nodes) for row in result.members], result


def test_a_kink_in_the_data_becomes_part_of_every_members_law(caplog):
    kinked, result = _round(lambda x: np.minimum(x, 0.5), caplog)
    assert all(kinked), [str(row[0].nodes) for row in result.members]
    assert "laws with fmax,fmin (of 3 members): {'y': 3}" in caplog.text
    plain, _ = _round(lambda x: np.minimum(x, 0.5), caplog, alternate=False)
    assert not any(plain)  # the default operators have no hinge


def test_a_smooth_law_stays_smooth(caplog):
    kinked, result = _round(lambda x: np.sin(1.5 * x) + 0.3 * x, caplog)
    assert not any(kinked), [str(row[0].nodes) for row in result.members]


def test_which_laws_leave_rows_undescribed():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (400, 1))
    free, t = Expression((("var", 0),), 1), x[:, 0].copy()
    assert undescribed_fraction(free, x, t) == 0  # exact
    assert undescribed_fraction(free, x, t + 0.05 * rng.standard_normal(400)) == 0  # its noise
    assert undescribed_fraction(free, x, t + 0.3 * rng.uniform(-1, 1, 400)) == 0  # an error spread over every row
    rail = x[:, 0] > 0.9
    assert undescribed_fraction(free, x, np.where(rail, 0.0, t)) == rail.mean()  # 5 % of rows against a rail
    assert undescribed_fraction(free, x, np.where(rail, t - 0.01, t)) == 0  # a kink below 1e-3 of the variance


def test_the_searches_of_an_output_take_the_operator_sets_in_turn():
    hinges = {"alternative_symbols": "fmin,fmax"}
    model = SymbolicEnsemble(2, 2, "cpu", TINY_OPERON, selection=hinges)
    assert model.settings.operator_sets() == (None, SMOOTH + ",fmin,fmax")
    assert SymbolicEnsemble(2, 2, "cpu", TINY_OPERON).settings.operator_sets() == (None, SMOOTH + ",div,exp,log")
    assert SymbolicEnsemble(2, 2, "cpu", TINY_OPERON, selection={"alternative_symbols": None}
                            ).settings.operator_sets() == ()
    with_hinges = {**TINY_OPERON, "allowed_symbols": SMOOTH + ",fmax,fmin"}
    assert SymbolicEnsemble(2, 2, "cpu", with_hinges, selection=hinges).settings.operator_sets() == ()  # nothing to add


def test_unknown_alternative_symbols_are_refused_with_the_valid_ones():
    with pytest.raises(ConfigError, match=r"selection.alternative_symbols=fmin,hinge: unknown symbol\(s\) 'hinge'; "
                                          "valid symbols: "):
        SymbolicEnsemble(2, 2, "cpu", TINY_OPERON, selection={"alternative_symbols": "fmin,hinge"})


def test_a_regressor_without_operator_sets_reports_that_they_are_not_applied(caplog):
    sindy = {"_target_": "mbrl_symbolic.regressors.SINDyRegressor", "degree": 1, "n_frequencies": 0}
    with caplog.at_level("WARNING"):
        model = SymbolicEnsemble(2, 2, "cpu", sindy, selection={"alternative_symbols": "fmin,fmax"})
    assert model.settings.operator_sets() == ()
    assert "selection.alternative_symbols=fmin,fmax is not applied: mbrl_symbolic.regressors.SINDyRegressor has " \
           "no allowed_symbols" in caplog.text


def test_a_search_cap_of_one_search_per_output_still_searches_each_operator_set():
    # 7 members x 5 outputs under a cap of 5 would leave one search per output: the regressor's symbols.
    hinges = {"alternative_symbols": "fmin,fmax"}
    model = SymbolicEnsemble(5, 5, "cpu", TINY_OPERON, ensemble_size=7, budget={"max_searches": 5}, selection=hinges)
    assert model.settings.shared_searches(7, 5) == 2
    assert SymbolicEnsemble(5, 5, "cpu", TINY_OPERON, ensemble_size=7, budget={"max_searches": 5},
                            selection={"alternative_symbols": None}
                            ).settings.shared_searches(7, 5) == 1  # without the alternation the cap holds
