"""Shared searches (budget.max_searches): a few searches per output on all members' rows, whose
candidates every member chooses among and refits on its own rows, so that a round's cost stops
growing with the ensemble; and noise models fitted on the final laws."""
import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from conftest import TINY_OPERON
from mbrl_symbolic import ConfigError, SymbolicEnsemble
from mbrl_symbolic.backends import SerialBackend
from mbrl_symbolic.fitting import FitSettings, canonical_rows, fit_round, mse
from mbrl_symbolic.settings import BudgetConfig, NoiseConfig, SelectionConfig


class RecordingBackend(SerialBackend):
    """The serial backend, keeping the names of the jobs it ran."""

    def __init__(self):
        super().__init__()
        self.names = []

    def run(self, jobs):
        self.names.extend(job.name for job in jobs)
        return super().run(jobs)


def _data(members=3, n=200, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-2, 2, (n, 2))
    y = np.stack([np.sin(1.5 * x[:, 0]) + 0.3 * x[:, 1], x[:, 0] * x[:, 1]], axis=1)
    y = y + 0.01 * rng.standard_normal(y.shape)
    return [canonical_rows(x[i], y[i]) for i in rng.integers(0, n, (members, n))]


def _settings(**kwargs):
    # One operator set, so that the searches per output are the cap's share alone (test_operator_sets.py
    # covers the alternation).
    kwargs.setdefault("selection", SelectionConfig(alternative_symbols=None))
    return FitSettings(regressor=OmegaConf.create({**TINY_OPERON, "n_threads": 1}), observations=2, **kwargs)


def test_shared_searches_run_per_output_not_per_member_and_each_member_refits_its_own_constants():
    data, backend = _data(), RecordingBackend()
    result = fit_round(data, _settings(budget=BudgetConfig(max_searches=4)), seed=0, round_index=0, backend=backend,
                       names=["a", "b"])
    assert sorted(backend.names) == ["shared search 0 a", "shared search 0 b", "shared search 1 a",
                                     "shared search 1 b"]
    for o in range(2):
        structures = {tuple(n for n in result.members[m][o].nodes if n[0] != "const") for m in range(3)}
        for m, (x, y) in enumerate(data):
            law = result.members[m][o]
            # Chosen among the shared candidates (its front), constants refitted on its own rows.
            assert any(tuple(e.expression.nodes) == tuple(law.nodes) for e in result.fronts[m][o])
            assert mse(law, (x, y[:, o])) < 0.1 * np.var(y[:, o])
        assert len(structures) == 1  # one shell, one choice: the members differ in their constants only
        for m, rows in enumerate(data):  # each member's constants fit its own rows better than the others' do
            own = mse(result.members[m][o], (rows[0], rows[1][:, o]))
            assert all(own < mse(result.members[k][o], (rows[0], rows[1][:, o])) for k in range(3) if k != m)
    assert np.isfinite(result.beyond).all() and np.isfinite(result.inside).all()


def test_an_output_whose_laws_all_still_hold_gets_no_shared_search():
    settings = _settings(budget=BudgetConfig(max_searches=2))
    first = fit_round(_data(), settings, seed=0, round_index=0, names=["a", "b"])
    backend = RecordingBackend()
    second = fit_round(_data(seed=1), settings, seed=0, round_index=1, backend=backend, names=["a", "b"],
                       previous=(first.members, first.errors))
    held = [all(second.reused[m][o] for m in range(3)) for o in range(2)]
    assert any(held), second.reused  # new rows of the same system
    assert backend.names == [f"shared search 0 {name}" for name, kept in zip("ab", held) if not kept]


def test_too_few_rows_for_a_shell_fall_back_to_the_members_own_searches(caplog):
    data, backend = _data(n=8), RecordingBackend()
    with caplog.at_level("INFO"):
        fit_round(data, _settings(budget=BudgetConfig(max_searches=2), shell_fraction=0.2), seed=0, round_index=0,
                  backend=backend)
    assert "each member searches its own rows instead of 1 shared searches per output" in caplog.text
    assert len(backend.names) == 6


def test_noise_models_are_fitted_on_the_residuals_of_the_final_laws():
    data = _data()
    settings = _settings(budget=BudgetConfig(max_searches=2), noise=NoiseConfig(model="constant"))
    result = fit_round(data, settings, seed=0, round_index=0)
    union = np.unique(np.concatenate([np.concatenate(d, axis=1) for d in data]), axis=0)
    for m in range(3):
        for o in range(2):
            law, logvar = result.members[m][o], result.logvars[m][o]
            residual = mse(law, (union[:, :2], union[:, 2 + o]))
            # A constant log-variance near the law's own residual variance (0.01^2 plus its misfit).
            assert abs(float(logvar.nodes[0][1]) - np.log(residual)) < 1.5, (m, o)


def test_the_search_cap_gives_each_output_its_share_of_shared_searches(caplog):
    one_set = {"alternative_symbols": None}
    with caplog.at_level("INFO"):
        model = SymbolicEnsemble(5, 5, "cpu", TINY_OPERON, ensemble_size=7, budget={"max_searches": 18},
                                 selection=one_set)
    assert model.settings.shared_searches(7, 5) == 3
    assert SymbolicEnsemble(4, 2, "cpu", TINY_OPERON, ensemble_size=7, budget={"max_searches": 18}, selection=one_set
                            ).settings.shared_searches(7, 2) is None  # 14 searches: the members search their own rows
    assert SymbolicEnsemble(5, 5, "cpu", TINY_OPERON, ensemble_size=7, budget={"max_searches": 2}, selection=one_set
                            ).settings.shared_searches(7, 5) == 1
    assert SymbolicEnsemble(5, 5, "cpu", TINY_OPERON, ensemble_size=7, budget={"max_searches": 2}
                            ).settings.shared_searches(7, 5) == 2  # the default's two operator sets: one search each
    assert SymbolicEnsemble(5, 5, "cpu", TINY_OPERON, budget={"max_searches": None}).settings.shared_searches(7, 5) is None


def test_without_the_held_out_shell_the_members_search_their_own_rows():
    model = SymbolicEnsemble(5, 5, "cpu", TINY_OPERON, budget={"max_searches": 18}, selection={"holdout": "out_of_bag"})
    assert model.settings.shared_searches(7, 5) is None


def test_zero_searches_are_refused():
    with pytest.raises(ConfigError, match="budget.max_searches"):
        SymbolicEnsemble(2, 2, "cpu", TINY_OPERON, budget={"max_searches": 0})


def test_an_ensemble_with_shared_searches_predicts_its_training_data():
    rng = np.random.default_rng(0)
    x = torch.tensor(rng.uniform(-1, 1, (3, 150, 2)))
    y = torch.stack([torch.sin(2 * x[..., 0]), x[..., 0] * x[..., 1]], -1)
    model = SymbolicEnsemble(2, 2, "cpu", {**TINY_OPERON, "n_threads": 1}, ensemble_size=3,
                             budget={"max_searches": 2}).fit(x, y)
    prediction = model.forward(x[0], use_propagation=False)[0].detach()
    assert prediction.shape == (3, 150, 2)
    assert float(((prediction - y[0]) ** 2).mean()) < 0.05 * float(y.var())
