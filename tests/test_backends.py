"""Where a round's fits run (serial, worker processes, Ray), reuse of laws that still hold, search on
a sample of the rows, and the progress bar; all with real Operon fits."""
import json
import os
import time

import numpy as np
import omegaconf
import pytest
import torch

from conftest import TINY_OPERON, toy_transitions
from mbrl_symbolic import SymbolicEnsemble
from mbrl_symbolic.backends import BACKENDS, FitError, SerialBackend
from mbrl_symbolic.evaluation import compile_expression
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.fitting import FitSettings, canonical_rows, fit_round, refit_constants
from mbrl_symbolic.fitting.jobs import run_jobs
from mbrl_symbolic.settings import BudgetConfig
from mbrl_symbolic.regressors import SINDyRegressor

SEARCH = dict(TINY_OPERON, objectives=["r2", "length"], chunks=2)


def _data(n=80, members=3, seed=0):
    obs, act, next_obs, reward = toy_transitions(n, seed)
    x = np.concatenate([obs, act], 1).astype(np.float64)
    y = np.concatenate([next_obs - obs, reward[:, None]], 1).astype(np.float64)
    rng = np.random.default_rng(seed)
    return [canonical_rows(*(a[rng.integers(0, n, n)] for a in (x, y))) for _ in range(members)]


def _equations(result):
    return json.dumps([[e.to_json() for e in row] for row in result.members])


@pytest.mark.parametrize("backend, n_jobs", [("processes", 1), ("processes", 2), ("ray", 2)])
def test_every_backend_gives_the_serial_equations(backend, n_jobs):
    if backend == "ray":
        pytest.importorskip("ray", reason="make setup installs Ray for this test")
    settings = FitSettings(omegaconf.OmegaConf.create(SEARCH))
    data = _data()
    serial = fit_round(data, settings, seed=3, round_index=0)
    parallel = BACKENDS[backend](n_jobs)
    try:
        other = fit_round(data, settings, seed=3, round_index=0, backend=parallel)
    finally:
        parallel.close()
    assert _equations(other) == _equations(serial)
    assert [[f.size for f in front] for row in other.fronts for front in row] == \
           [[f.size for f in front] for row in serial.fronts for front in row]


class FailingRegressor(SINDyRegressor):
    """The real SINDy adapter with a bug: every fit fails, or kills its worker process (tests only)."""

    def __init__(self, kill: bool = False, **kwargs):
        super().__init__(**kwargs)
        self.kill = kill

    def fit(self, X, y, eval_set=None):
        if self.kill:
            os._exit(3)
        raise ZeroDivisionError("a bug in a regressor")


@pytest.mark.parametrize("backend, kill, message", [
    ("serial", False, r"member 0 s' failed: ZeroDivisionError: a bug in a regressor"),
    ("processes", False, r"member \d (s'|reward) failed: ZeroDivisionError: a bug in a regressor"),
    ("processes", True, r"member \d (s'|reward) failed: TerminatedWorkerError"),
])
def test_a_failing_fit_is_one_clear_error_and_nothing_is_half_updated(backend, kill, message):
    regressor = {"_target_": "test_backends.FailingRegressor", "kill": kill}
    ens = SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=regressor, ensemble_size=2,
                           backend={"name": backend}, variables={"obs_names": ["s"], "act_names": ["a"]})
    before = ens.get_extra_state()
    rows = _data(60, 2)
    ens.update(torch.tensor(np.stack([r[0][:40] for r in rows])), target=torch.tensor(np.stack([r[1][:40] for r in rows])))
    with pytest.raises(FitError, match=message):
        ens.forward(torch.zeros(3, 2))
    assert ens.get_extra_state() == before and ens.fit_rounds == 0
    assert ens._pending  # the rows stay, so the next prediction tries the round again


def test_a_law_that_still_holds_is_kept_with_refitted_constants_and_not_searched():
    counting = {"_target_": "test_symbolic_ensemble.CountingSINDy", "degree": 2, "n_frequencies": 0}
    from test_symbolic_ensemble import CountingSINDy

    rng = np.random.default_rng(0)

    def rows(n):  # s' - s = 0.5 a, r = s * a: both in SINDy's library, so every member finds them
        x = rng.uniform(-1, 1, (2, n, 2))
        return torch.tensor(x), torch.tensor(np.stack([0.5 * x[..., 1], x[..., 0] * x[..., 1]], -1))

    ens = SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=counting, ensemble_size=2,
                           reuse={"tolerance": 1.0})
    CountingSINDy.fits = 0
    x, y = rows(40)
    ens.update(x, target=y)
    ens.forward(torch.zeros(1, 2))
    assert CountingSINDy.fits == 4 and ens.fit_rounds == 1
    x2, y2 = rows(60)  # new rows from the same law: nothing to search
    ens.update(torch.cat([x, x2], 1), target=torch.cat([y, y2], 1))
    ens.forward(torch.zeros(1, 2))
    assert CountingSINDy.fits == 4 and ens.fit_rounds == 2
    x3 = torch.tensor(rng.uniform(-1, 1, (2, 60, 2)))  # the reward's law changes: that output is searched again
    y3 = torch.stack([0.5 * x3[..., 1], x3[..., 0] + 2 * x3[..., 1] ** 2], -1)
    ens.update(torch.cat([x, x2, x3], 1), target=torch.cat([y, y2, y3], 1))
    ens.forward(torch.zeros(1, 2))
    assert CountingSINDy.fits == 4 + 2 and ens.fit_rounds == 3


def test_a_kept_law_is_measured_against_its_error_when_searched_so_it_cannot_drift_round_by_round():
    rng = np.random.default_rng(3)
    law = Expression((("var", 0),), 2)  # no constants: its held-out error is the noise's variance

    def members(noise_variance, n=3000):
        x = rng.uniform(-1, 1, (n, 2))
        y = x[:, :1] + np.sqrt(noise_variance) * rng.standard_normal((n, 1))
        return [canonical_rows(x[i], y[i]) for i in rng.integers(0, n, (2, n))]

    settings = FitSettings(omegaconf.OmegaConf.create(SEARCH))
    searched = [[0.01], [0.01]]  # its held-out error in the round it was searched
    second = fit_round(members(0.015), settings, seed=0, round_index=1, previous=([[law], [law]], searched))
    assert all(r[0] for r in second.reused), second.errors
    assert second.errors == searched  # the reference the next round compares against, not 0.015
    # 2.5x its error when searched: searched again, although within 2x of the 0.015 of the round before
    third = fit_round(members(0.025), settings, seed=0, round_index=2, previous=(second.members, second.errors))
    assert not any(r[0] for r in third.reused), third.errors


def test_refitting_constants_recovers_the_law_from_a_perturbed_expression():
    rng = np.random.default_rng(1)
    x = rng.uniform(-2, 2, (500, 2))
    t = 0.7 * np.sin(1.3 * x[:, 0]) + 0.02 * x[:, 1]
    e = Expression((("add",), ("mul",), ("const", 0.5), ("sin",), ("mul",), ("const", 1.0), ("var", 0),
                    ("mul",), ("const", 0.1), ("var", 1)), 2)
    assert np.allclose(refit_constants(e, x, t).constants, [0.7, 1.3, 0.02], atol=1e-8)


class RecordingSINDy(SINDyRegressor):
    """The real SINDy adapter, recording how many rows each fit saw (tests only)."""

    rows = []

    def fit(self, X, y, eval_set=None):
        RecordingSINDy.rows.append(len(X))
        return super().fit(X, y, eval_set)


def test_searches_see_a_sample_and_constants_come_from_all_rows():
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 1, (2, 300, 2))
    law = np.stack([0.25 * x[..., 0] + 0.5 * x[..., 0] * x[..., 1] - 0.3 * x[..., 1] ** 2, x[..., 0] * x[..., 1]], -1)
    y = law + rng.normal(0, 0.05, law.shape)  # noise: the 50-row and the 300-row optima differ
    regressor = {"_target_": "test_backends.RecordingSINDy", "n_frequencies": 0}
    settings = FitSettings(omegaconf.OmegaConf.create(regressor), BudgetConfig(search_rows=50))
    RecordingSINDy.rows = []
    result = fit_round([canonical_rows(x[m], y[m]) for m in range(2)], settings, seed=0, round_index=0)
    assert RecordingSINDy.rows and max(RecordingSINDy.rows) == 50
    member = result.members[0][0]
    constants = torch.tensor(member.constants, dtype=torch.float64, requires_grad=True)
    program = compile_expression(member, 0)
    loss = ((program(torch.tensor(x[0]), constants) - torch.tensor(y[0, :, 0])) ** 2).mean()
    (gradient,) = torch.autograd.grad(loss, constants)
    # Fitted on all 300 rows, not on the 50 the search saw: the squared error's gradient there is
    # 9e-5 (the refit's Huber loss, not squares, is at its minimum); a 50-row fit's is 2e-2 to 3e-2.
    assert gradient.abs().max() < 1e-3


def test_the_progress_bar_counts_the_fits(capsys):
    settings = FitSettings(omegaconf.OmegaConf.create({"_target_": "mbrl_symbolic.regressors.SINDyRegressor"}))
    fit_round(_data(40, 2), settings, seed=0, round_index=0, progress=True)
    assert "symbolic fit 1" in capsys.readouterr().err
    fit_round(_data(40, 2), settings, seed=0, round_index=0)  # not a terminal: quiet
    assert "symbolic fit" not in capsys.readouterr().err


def _recorded_max_time(max_time):
    return max_time


@pytest.mark.parametrize("backend", ["serial", "processes"])
def test_a_round_time_limit_gives_each_fit_a_whole_second_not_zero(backend):
    # 2 s for 8 fits is a quarter second each: floored to 0, every search would stop after one
    # piece. A deadline already past leaves a sequential round nothing: still a second each.
    runner = SerialBackend() if backend == "serial" else BACKENDS[backend](2)
    specs = [(f"job {i}", lambda t: (t,)) for i in range(8)]
    try:
        shares = run_jobs(specs, _recorded_max_time, runner, 2.0, time.perf_counter() - 1, "jobs", False)
    finally:
        runner.close()
    assert shares == [1] * 8
    assert run_jobs(specs, _recorded_max_time, SerialBackend(), None, None, "jobs", False) == [None] * 8


class SlowSINDy(SINDyRegressor):
    """The real SINDy adapter with a ``max_time`` that each fit spends in full (tests only)."""

    def __init__(self, max_time=None, **kwargs):
        super().__init__(**kwargs)
        self.max_time = max_time

    def fit(self, X, y, eval_set=None):
        time.sleep(self.max_time or 0)
        return super().fit(X, y, eval_set)


def test_a_round_stopped_by_its_safety_net_says_so_loudly(tmp_path):
    ens = SymbolicEnsemble(2, 2, "cpu", {"_target_": "test_backends.SlowSINDy"}, ensemble_size=1,
                           budget={"fit_time_limit": 1.0})
    x, y = _data(40, 1)[0]
    with pytest.warns(RuntimeWarning, match=r"2 of 2 searches of symbolic fit 1 stopped at the 1 s safety net"):
        ens.fit(x, y)
    assert ens.time_bound_fits == 2
    ens.save(tmp_path)
    assert "2 searches stopped at the wall-time safety net" in (tmp_path / "equations.md").read_text()
