"""SymbolicEnsemble inside MBRL-lib's own wrapper and trainer: the contract stock PETS relies on."""
import copy
import json

import numpy as np
import omegaconf
import pytest
import sympy
import torch

import mbrl.models
import mbrl.util.common
from mbrl.util.replay_buffer import ReplayBuffer

from conftest import TINY_OPERON, toy_transitions
from mbrl_symbolic import ModelFileError, SymbolicEnsemble
from mbrl_symbolic.models.symbolic_ensemble import MODEL_FNAME
from mbrl_symbolic.regressors import SINDyRegressor


class CountingSINDy(SINDyRegressor):
    """The real SINDy adapter, counting its fits (tests only)."""

    fits = 0

    def fit(self, X, y):
        CountingSINDy.fits += 1
        return super().fit(X, y)


COUNTING = {"_target_": "test_symbolic_ensemble.CountingSINDy", "degree": 2, "n_frequencies": 1}


def make_model(regressor=None, ensemble_size=4, propagation="random_model", seed=0, num_elites=2):
    ensemble = SymbolicEnsemble(
        in_size=2, out_size=2, device="cpu", regressor=regressor or TINY_OPERON,
        ensemble_size=ensemble_size, propagation_method=propagation, seed=seed,
        obs_names=["s"], act_names=["a"], num_elites=num_elites)
    return mbrl.models.OneDTransitionRewardModel(
        ensemble, target_is_delta=True, normalize=False, learned_rewards=True, num_elites=num_elites)


def make_buffer(n, seed=0):
    buffer = ReplayBuffer(10_000, (1,), (1,), rng=np.random.default_rng(seed))
    for o, a, n_o, r in zip(*toy_transitions(n, seed)):
        buffer.add(o, a, n_o, r, False, False)
    return buffer


def train_round(model, buffer, epochs=3, batch=32, trainer=None, work_dir=None):
    trainer = trainer or mbrl.models.ModelTrainer(model, optim_lr=1e-3)
    cfg = omegaconf.OmegaConf.create({
        "model_batch_size": batch, "validation_ratio": 0.2, "num_epochs_train_model": epochs, "patience": 2})
    mbrl.util.common.train_model_and_save_model_and_data(model, trainer, cfg, buffer, work_dir=work_dir)
    return trainer


@pytest.fixture(scope="module")
def trained():
    model = make_model(ensemble_size=4)
    train_round(model, make_buffer(120))
    return model


@pytest.mark.parametrize("epochs, batch", [(1, 8), (5, 8), (3, 1000)])
def test_one_search_per_member_and_output_per_round(epochs, batch):
    CountingSINDy.fits = 0
    model = make_model(COUNTING, ensemble_size=3)
    buffer = make_buffer(60)
    trainer = train_round(model, buffer, epochs=epochs, batch=batch)
    assert CountingSINDy.fits == 3 * 2
    for o, a, n_o, r in zip(*toy_transitions(20, seed=5)):
        buffer.add(o, a, n_o, r, False, False)
    train_round(model, buffer, epochs=epochs, batch=batch, trainer=trainer)
    assert CountingSINDy.fits == 2 * 3 * 2
    assert model.model.fit_rounds == 2


def test_elites_are_set_by_the_trainer(trained):
    elites = trained.model.elite_models
    assert len(elites) == 2 and len(set(elites)) == 2


def test_forward_shapes_for_every_propagation_method(trained):
    ens = trained.model
    x = torch.randn(30, 2)
    ens.set_propagation_method(None)
    assert ens.forward(x)[0].shape == (4, 30, 2)
    assert ens.forward(torch.randn(4, 30, 2))[0].shape == (4, 30, 2)
    per_member = ens.forward(x)[0]
    for method in ("random_model", "fixed_model", "expectation"):
        ens.set_propagation_method(method)
        state = trained.reset(torch.zeros(30, 1), rng=torch.Generator().manual_seed(0))
        out = ens.forward(x, rng=torch.Generator().manual_seed(1), propagation_indices=state["propagation_indices"])[0]
        assert out.shape == (30, 2)
        elite_out = per_member[ens.elite_models]
        if method == "expectation":
            torch.testing.assert_close(out, elite_out.mean(0))
        else:  # every row comes from one elite member, never from a non-elite one
            match = (elite_out - out[None]).abs().amax(-1) < 1e-6
            assert match.any(0).all()
    ens.set_propagation_method("random_model")


def test_fixed_model_uses_the_indices_of_reset(trained):
    ens = trained.model
    ens.set_propagation_method("fixed_model")
    x = torch.randn(40, 2)
    state = trained.reset(torch.zeros(40, 1), rng=torch.Generator().manual_seed(0))
    first = ens.forward(x, propagation_indices=state["propagation_indices"])[0]
    again = ens.forward(x, propagation_indices=state["propagation_indices"])[0]
    torch.testing.assert_close(first, again)
    with pytest.raises(ValueError, match="propagation_indices"):
        ens.forward(x)
    ens.set_propagation_method("random_model")


def test_model_env_plans_through_the_wrapper(trained):
    import gymnasium as gym
    import mbrl.env.termination_fns as term_fns

    env = gym.make("mbrl_symbolic/Toy1D-v0")
    model_env = mbrl.models.ModelEnv(env, trained, term_fns.no_termination, None, generator=torch.Generator())
    obs = torch.zeros(12, 1)
    state = model_env.reset(obs.numpy(), return_as_np=False)
    next_obs, reward, done, _ = model_env.step(torch.full((12, 1), 0.5), state, sample=True)
    assert next_obs.shape == (12, 1) and reward.shape == (12, 1)
    assert torch.isfinite(next_obs).all() and torch.isfinite(reward).all()


def test_state_dict_round_trip_restores_predictions(trained):
    x = torch.randn(25, 2)
    state = copy.deepcopy(trained.state_dict())
    fresh = make_model(ensemble_size=4)
    fresh.load_state_dict(state)
    fresh.set_elite(trained.model.elite_models)
    torch.testing.assert_close(fresh.model.forward(x, use_propagation=False)[0],
                               trained.model.forward(x, use_propagation=False)[0])


def test_trainer_restores_the_best_state_of_a_round():
    model = make_model(ensemble_size=3)
    buffer = make_buffer(80)
    seen = []
    trainer = mbrl.models.ModelTrainer(model, optim_lr=1e-3)
    dtrain, dval = mbrl.util.common.get_basic_buffer_iterators(buffer, 32, 0.2, ensemble_size=3)
    trainer.train(dtrain, dval, num_epochs=4, patience=10,
                  callback=lambda m, it, ep, loss, score, best: seen.append(score.clone()))
    # The first epoch fits; the others see the same data, fit nothing and score the same.
    assert all(torch.equal(s, seen[0]) for s in seen[1:])
    assert model.model.fit_rounds == 1


def test_gradients_reach_inputs_and_constants(trained):
    ens = trained.model
    x = torch.randn(10, 2, requires_grad=True)
    ens.constants.grad = None
    ens.forward(x, use_propagation=False)[0].sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all()
    assert isinstance(ens.constants, torch.nn.Parameter) and ens.constants.grad is not None


def test_float64_inputs_give_float64_outputs(trained):
    out = trained.model.forward(torch.randn(5, 2, dtype=torch.float64), use_propagation=False)[0]
    assert out.dtype == torch.float64


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
def test_runs_on_cuda(trained):
    x = torch.randn(50, 2)
    cpu = trained.model.forward(x, use_propagation=False)[0]
    gpu = copy.deepcopy(trained.model).to("cuda")
    gpu.device = torch.device("cuda")
    torch.testing.assert_close(gpu.forward(x.cuda(), use_propagation=False)[0].cpu(), cpu, rtol=1e-5, atol=1e-6)


def test_equations_are_next_state_equations_in_raw_variables(trained):
    eqs = trained.model.equations()
    assert [str(e.lhs) for e in eqs] == ["s'", "reward"]
    s, a = sympy.symbols("s a")
    for s_v, a_v in [(0.3, 0.5), (-1.7, -0.9), (4.0, 1.0)]:  # (4, 1) is far outside the data
        assert float(eqs[0].rhs.subs({s: s_v, a: a_v})) == pytest.approx(s_v + a_v, abs=1e-3)
    x = torch.tensor([[0.3, 0.5]])
    member = trained.model.elite_models[0]
    reward = trained.model.forward(x, use_propagation=False)[0][member, 0, 1].detach()
    assert float(eqs[1].rhs.subs({s: 0.3, a: 0.5})) == pytest.approx(float(reward), rel=1e-5, abs=1e-6)


def test_save_writes_model_and_equations_and_load_is_identical(trained, tmp_path):
    trained.save(tmp_path)
    report = json.loads((tmp_path / "equations.json").read_text())
    assert report["elite_models"] == trained.model.elite_models
    assert "s'" in report["members"][0]["equations"]
    assert "$$" in (tmp_path / "equations.md").read_text()
    fresh = make_model(ensemble_size=4)
    fresh.load(tmp_path)
    x = torch.randn(64, 2)
    assert torch.equal(fresh.model.forward(x, use_propagation=False)[0],
                       trained.model.forward(x, use_propagation=False)[0])
    assert fresh.model.elite_models == trained.model.elite_models


def test_create_one_dim_tr_model_loads_a_saved_model(trained, tmp_path):
    trained.save(tmp_path)
    cfg = omegaconf.OmegaConf.create({
        "dynamics_model": {"_target_": "mbrl_symbolic.SymbolicEnsemble", "_recursive_": False,
                           "device": "cpu", "ensemble_size": 4, "regressor": TINY_OPERON,
                           "obs_names": ["s"], "act_names": ["a"]},
        "algorithm": {"learned_rewards": True, "target_is_delta": True, "normalize": False},
        "overrides": {"num_elites": 2}})
    loaded = mbrl.util.common.create_one_dim_tr_model(cfg, (1,), (1,), model_dir=tmp_path)
    x = torch.randn(16, 2)
    assert torch.equal(loaded.model.forward(x, use_propagation=False)[0],
                       trained.model.forward(x, use_propagation=False)[0])


def _document(trained, tmp_path):
    trained.save(tmp_path)
    return json.loads((tmp_path / MODEL_FNAME).read_text())


@pytest.mark.parametrize("corrupt, message", [
    (lambda text: text[: len(text) // 2], "cannot load"),
    (lambda text: "", "cannot load"),
    (lambda text: text.replace('"version": 1', '"version": 99'), "version 99"),
    (lambda text: text.replace('"format": "mbrl_symbolic.SymbolicEnsemble"', '"format": "pickle"'), "not a"),
    (lambda text: text.replace('["add"]', '["__import__"]', 1), "unknown operator '__import__'"),
    (lambda text: text.replace('"in_size": 2', '"in_size": 3'), "in_size=3"),
    (lambda text: text.replace('"elite_models": [', '"elite_models": [99, '), "elite_models"),
    (lambda text: text.replace('"output_low": [', '"output_low": [NaN, '), "non-finite"),
])
def test_corrupted_or_hostile_files_are_refused(trained, tmp_path, corrupt, message):
    trained.save(tmp_path)
    path = tmp_path / MODEL_FNAME
    path.write_text(corrupt(path.read_text()))
    fresh = make_model(ensemble_size=4)
    before = fresh.model.get_extra_state()
    with pytest.raises(ModelFileError, match=message):
        fresh.load(tmp_path)
    assert fresh.model.get_extra_state() == before  # nothing half-loaded


def test_same_seed_same_equations_other_seed_other_equations():
    def fit(seed):
        model = make_model(seed=seed, ensemble_size=2, num_elites=1)
        train_round(model, make_buffer(60, seed=1))
        return json.dumps(model.model.get_extra_state()["members"])

    assert fit(3) == fit(3)
    assert fit(3) != fit(4)


def test_non_finite_predictions_are_guarded_and_counted(trained):
    ens = copy.deepcopy(trained.model)
    state = ens.get_extra_state()
    # 1 / (s - s): division by zero; exp(exp(exp(a))): overflow; log(s) for s < 0: NaN
    bad = [[["div"], ["const", 1.0], ["sub"], ["var", 0], ["var", 0]],
           [["exp"], ["exp"], ["exp"], ["mul"], ["const", 30.0], ["var", 1]]]
    state["members"] = [bad for _ in state["members"]]
    ens.set_extra_state(state)
    ens.nonfinite_outputs.zero_()
    x = torch.tensor([[1.0, 1.0], [-2.0, 0.5]])
    out = ens.forward(x, use_propagation=False)[0]
    assert torch.isfinite(out).all()
    assert int(ens.nonfinite_outputs) == 4 * 2 * 2
    assert (out <= ens.output_high.float()).all() and (out >= ens.output_low.float()).all()


@pytest.mark.parametrize("kwargs, message", [
    ({"ensemble_size": 0}, "ensemble_size must be an integer >= 1"),
    ({"num_elites": 9}, "num_elites=9 exceeds"),
    ({"propagation_method": "ts_inf"}, "propagation_method='ts_inf'"),
    ({"regressor": dict(TINY_OPERON, allowed_symbols="add,mul,frobnicate")}, "unknown symbol.*frobnicate"),
    ({"regressor": {"_target_": "no.such.Regressor"}}, "cannot build no.such.Regressor"),
    ({"regressor": {"_target_": "builtins.dict"}}, "has no fit"),
    ({"regressor": {"population_size": 10}}, "needs a _target_"),
    ({"regressor": dict(TINY_OPERON, max_evaluations=-5)}, "max_evaluations must be a positive"),
    ({"out_size": 5}, "do not describe"),
    ({"obs_names": ["s", "t"]}, "obs_names must list 1"),
])
def test_bad_configuration_is_explained(kwargs, message):
    args = dict(in_size=2, out_size=2, device="cpu", regressor=TINY_OPERON, num_elites=2)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        SymbolicEnsemble(**args)


def test_bad_shapes_are_explained(trained):
    with pytest.raises(ValueError, match=r"input must be \(B, 2\)"):
        trained.model.forward(torch.randn(5, 3))
    with pytest.raises(ValueError, match="target must have shape"):
        trained.model.eval_score(torch.randn(5, 2), torch.randn(5, 3))


def test_non_finite_training_rows_are_dropped_and_counted():
    model = make_model(ensemble_size=2, num_elites=1)
    buffer = make_buffer(50)
    buffer.add(np.array([np.nan], np.float32), np.array([0.1], np.float32), np.array([0.2], np.float32), 1.0, False, False)
    buffer.add(np.array([0.3], np.float32), np.array([0.1], np.float32), np.array([0.4], np.float32), np.inf, False, False)
    train_round(model, buffer, epochs=1)
    assert model.model.dropped_rows > 0
    assert torch.isfinite(model.model.forward(torch.randn(8, 2), use_propagation=False)[0]).all()


def test_constant_targets_and_a_single_transition_fit_without_search():
    CountingSINDy.fits = 0
    ens = SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=COUNTING, ensemble_size=2)
    x = torch.randn(2, 1, 2)
    ens.update(x, target=torch.ones(2, 1, 2))
    out = ens.forward(torch.randn(3, 2), use_propagation=False)[0]
    torch.testing.assert_close(out, torch.ones(2, 3, 2))
    assert CountingSINDy.fits == 0
