"""The performance features of SymbolicEnsemble: the per-round time limit (real Operon fits), the
traced per-member prediction graphs inside the model, and scripts/bench.py's output (tiny mode)."""
import copy
import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import TINY_OPERON, python_command, toy_transitions
from mbrl_symbolic import SymbolicEnsemble
from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.expression import Expression

BENCH = Path(__file__).resolve().parents[1] / "scripts" / "bench.py"
# A search that would run for minutes: only the time limit can stop it.
ENDLESS_OPERON = dict(TINY_OPERON, population_size=500, generations=100_000, max_evaluations=10**9,
                      max_time=600, optimizer_iterations=5, n_threads=1)


def toy_batch(n: int, members: int):
    obs, act, next_obs, reward = (torch.as_tensor(a, dtype=torch.float32) for a in toy_transitions(n))
    x = torch.cat([obs, act], dim=1)
    y = torch.cat([next_obs - obs, reward[:, None]], dim=1)
    return x.expand(members, *x.shape), y.expand(members, *y.shape)


def ensemble(regressor, members=2, **kwargs):
    return SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=regressor, ensemble_size=members,
                            **kwargs)


def test_a_round_ends_within_its_time_limit():
    limit = 3.0
    # The limit bounds the searches; whether a stopped search's law leaves enough for a residual network
    # to train after it depends on the machine, so the residual is off here.
    ens = ensemble(ENDLESS_OPERON, members=1, budget={"fit_time_limit": limit}, residual=None)
    x, y = toy_batch(200, 1)
    ens.update(x, target=y)
    start = time.perf_counter()
    ens.forward(torch.zeros(3, 2), use_propagation=False)  # the round's 2 searches: 1 s, then the rest
    wall = time.perf_counter() - start
    # Margin: Operon checks its clock once per generation, and each later fit gets at least one.
    assert wall < limit + 1.5, wall
    assert ens.fit_rounds == 1 and ens.time_bound_fits >= 1
    # What the stopped searches found is a model. Which reward law a search has reached when the
    # clock stops depends on the machine and its load, and such a law may leave its domain at the
    # edge of the rows (one sqrt(c - ...) was NaN where |s + a| > 4.1, under load): the guard is what
    # covers that. The exact law of s' - s is a, a one-leaf tree that every first generation holds,
    # so the s' law's own values (unguarded) are finite and close on every training row.
    raw = ens.predict(x[0].numpy(), clip=False)
    assert np.isfinite(raw[0, :, 0]).all()
    assert ((raw[0, :, 0] - y[0, :, 0].numpy()) ** 2).mean() < 0.1 * y[0, :, 0].numpy().var()


def test_a_limit_that_does_not_bind_changes_nothing():
    def equations(limit):
        ens = ensemble(TINY_OPERON, budget={"fit_time_limit": limit})
        x, y = toy_batch(80, 2)
        ens.update(x, target=y)
        ens.forward(torch.zeros(1, 2), use_propagation=False)
        assert ens.time_bound_fits == 0
        return json.dumps(ens.get_extra_state()["members"])

    assert equations(None) == equations(1000.0)


@pytest.mark.parametrize("limit", [-1, 0, float("nan"), float("inf"), "ten", True])
def test_bad_time_limits_are_explained(limit):
    with pytest.raises(ConfigError, match="budget.*fit_time_limit"):
        ensemble(TINY_OPERON, budget={"fit_time_limit": limit})


def test_a_regressor_without_max_time_fits_unbounded_and_says_so(caplog):
    sindy = {"_target_": "mbrl_symbolic.regressors.SINDyRegressor", "degree": 2, "n_frequencies": 1}
    ens = ensemble(sindy, budget={"fit_time_limit": 5})
    assert ens.fit_time_limit is None
    assert "fit_time_limit=5 is not applied" in caplog.text


@pytest.fixture(scope="module")
def fitted():
    ens = ensemble(TINY_OPERON, members=3)
    x, y = toy_batch(100, 3)
    ens.update(x, target=y)
    ens.forward(torch.zeros(1, 2), use_propagation=False)
    return ens


def test_traced_graphs_are_rebuilt_for_new_expressions_and_copies(fitted):
    ens = copy.deepcopy(fitted)
    state = ens.get_extra_state()
    state["members"] = [[Expression.constant(2.5, 2).to_json(), [["var", 1]]] for _ in state["members"]]
    ens.set_extra_state(state)
    x = torch.randn(7, 2)
    out = ens.forward(x, use_propagation=False)[0]
    torch.testing.assert_close(out[:, :, 0], torch.full((3, 7), 2.5))
    torch.testing.assert_close(out[:, :, 1], x[:, 1].expand(3, 7))
    # the original keeps its own graphs
    assert not torch.equal(fitted.forward(x, use_propagation=False)[0], out)


def test_gradients_flow_through_the_traced_graphs(fitted):
    x = torch.randn(9, 2, requires_grad=True)
    fitted.constants.grad = None
    fitted.forward(x, use_propagation=False)[0].sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all()
    assert fitted.constants.grad is not None and fitted.constants.grad.abs().sum() > 0


def test_bench_tiny_writes_every_part(tmp_path):
    out = subprocess.run(python_command(str(BENCH), "measure.tiny=true", f"measure.out={tmp_path}",
                                        f"root_dir={tmp_path / 'exp'}"), cwd=tmp_path,
                         capture_output=True, text=True, timeout=300, env=dict(os.environ, HYDRA_FULL_ERROR="1"))
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    data = json.loads((tmp_path / "bench.json").read_text())
    models = ("symbolic", "mlp")
    assert {"settings", "commands", "train", "plan", "throughput", "pets"} <= set(data)
    assert data["settings"]["torch_num_threads"] == 1 and data["settings"]["operon_n_threads"] == 1
    for m in models:
        entry = data["train"][m]["40"]
        assert entry["wall_s"] > 0
        assert len(entry["nmse"]["elites_max"]) == 4 and all(v >= 0 for v in entry["nmse"]["all_max"])
        assert data["plan"][m]["step_s_median"] > 0 and data["plan"][m]["steps"] == 2
        assert data["throughput"][m]["63"] > 0
        assert data["pets"][m]["wall_s"] > 0 and data["pets"][m]["episode_rewards"]
    assert len(data["train"]["symbolic"]["40"]["equations_best_elite"]) == 4
    assert "| planning step (s, median) |" in out.stdout
