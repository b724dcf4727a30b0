"""SymbolicEnsemble inside MBRL-lib's own wrapper and trainer: the contract stock PETS relies on."""
from dataclasses import replace
import copy
import json

import numpy as np
import omegaconf
import pytest
import sympy
import torch

import mbrl.models
import mbrl.types
import mbrl.util.common
from mbrl.util.replay_buffer import ReplayBuffer

from conftest import TINY_OPERON, toy_transitions
from mbrl_symbolic import ModelFileError, SymbolicEnsemble
from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.persistence import MODEL_FNAME
from mbrl_symbolic.regressors import SINDyRegressor


class CountingSINDy(SINDyRegressor):
    """The real SINDy adapter, counting its fits (tests only)."""

    fits = 0

    def fit(self, X, y, eval_set=None):
        CountingSINDy.fits += 1
        return super().fit(X, y, eval_set)


COUNTING = {"_target_": "test_symbolic_ensemble.CountingSINDy", "degree": 2, "n_frequencies": 1}
SINDY = {"_target_": "mbrl_symbolic.regressors.SINDyRegressor", "degree": 2, "n_frequencies": 1}


def make_model(regressor=None, ensemble_size=4, propagation="random_model", seed=0, num_elites=2, pool=True):
    ensemble = SymbolicEnsemble(
        in_size=2, out_size=2, device="cpu", regressor=regressor or TINY_OPERON,
        ensemble_size=ensemble_size, propagation_method=propagation, seed=seed,
        variables={"obs_names": ["s"], "act_names": ["a"]}, reuse={"tolerance": None})
    ensemble.settings = replace(ensemble.settings, pool=pool)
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


# Member m trains on targets with noise NOISE[m]: the current fit ranks them 0, 2, 1, 3.
NOISE = [0.0, 0.3, 0.1, 0.6]


def _law(s, a):
    """A law the SINDy adapter represents exactly: s' = s + a, r = 0.5 s - a^2."""
    return s + a, 0.5 * s - a**2


def _batches(n, seed):
    rng = np.random.default_rng(seed)
    s, a = rng.uniform(-1, 1, (n, 1)), rng.uniform(-1, 1, (n, 1))
    next_s, r = _law(s, a)
    members = len(NOISE)
    noisy_r = r[None, :, 0] + np.array(NOISE)[:, None] * rng.standard_normal((members, n))
    train = mbrl.types.TransitionBatch(*(np.repeat(v[None], members, 0) for v in (s, a, next_s)),
                                       noisy_r, np.zeros((members, n), bool), np.zeros((members, n), bool))
    val = mbrl.types.TransitionBatch(s, a, next_s, r[:, 0], np.zeros(n, bool), np.zeros(n, bool))
    return [train], [val]


def _previous_round(model, quality):
    """Sets the previous round's expressions: member m's reward is the law plus quality[m]."""
    state = model.model.get_extra_state()
    law = [["add"], ["mul"], ["const", 0.5], ["var", 0], ["neg"], ["mul"], ["var", 1], ["var", 1]]
    state["members"] = [[[["var", 1]], [["add"], ["const", q]] + law] for q in quality]
    model.model.set_extra_state(state)


@pytest.mark.parametrize("previous", [None, [3e-3, 1e-3, 2e-3, 0.0]])
def test_elites_are_the_best_current_members_whatever_the_previous_round_scored(previous):
    # Each member its own noise: pooling would let the noisier members take the cleaner ones' laws.
    model = make_model(SINDY, ensemble_size=len(NOISE), num_elites=2, pool=False)
    if previous is not None:  # better than this round's fits, and ranked the other way round
        _previous_round(model, previous)
    train, val = _batches(60, seed=0)
    trainer = mbrl.models.ModelTrainer(model, optim_lr=1e-3)
    trainer.train(train, val, num_epochs=3, patience=2)
    scores = trainer.evaluate(val)  # the current expressions on the trainer's evaluation data
    assert sorted(scores.tolist()) == scores[[0, 2, 1, 3]].tolist()  # the members clearly differ
    assert model.model.elite_models == [0, 2]


def _constant_members(ens, elites):
    """Member m predicts the constants (10 m, 10 m + 1): every row shows which member made it."""
    state = ens.get_extra_state()
    state["members"] = [[[["const", 10.0 * m + o]] for o in range(ens.out_size)] for m in range(ens.num_members)]
    state["elite_models"] = list(elites)
    state["output_low"], state["output_high"] = [-1e3] * ens.out_size, [1e3] * ens.out_size
    ens.set_extra_state(state)
    return ens


@pytest.mark.parametrize("method", [None, "random_model", "fixed_model", "expectation"])
def test_each_row_comes_from_its_member(method):
    elites = [2, 0, 3]
    ens = _constant_members(SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=TINY_OPERON,
                                             ensemble_size=4, propagation_method=method), elites)
    x = torch.randn(50, 2)
    positions = ens.sample_propagation_indices(50, torch.Generator().manual_seed(3))
    out = ens.forward(x, rng=torch.Generator().manual_seed(3), propagation_indices=positions)[0].detach()
    if method is None:
        expected = torch.stack([torch.tensor([10.0 * m, 10.0 * m + 1]).expand(50, 2) for m in range(4)])
    elif method == "expectation":
        expected = torch.tensor([10.0 * np.mean(elites), 10.0 * np.mean(elites) + 1]).float().expand(50, 2)
    else:  # random_model draws the same positions from the same generator state
        member = torch.tensor(elites)[positions].float()
        expected = torch.stack([10 * member, 10 * member + 1], dim=1)
        assert len(set(positions.tolist())) == 3
    torch.testing.assert_close(out, expected)


def test_fixed_model_refuses_indices_beyond_the_elites():
    ens = _constant_members(SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=TINY_OPERON,
                                             ensemble_size=4, propagation_method="fixed_model"), [1, 3])
    with pytest.raises(ValueError, match=r"propagation_indices must lie in \[0, 2\)"):
        ens.forward(torch.randn(40, 2), propagation_indices=torch.full((40,), 2))
    with pytest.raises(ValueError, match="propagation_indices must be integers"):
        ens.forward(torch.randn(40, 2), propagation_indices=torch.zeros(40))
    rows = ens.forward(torch.randn(40, 2), propagation_indices=torch.full((40,), 1))[0]
    assert torch.equal(rows, torch.tensor([30.0, 31.0]).expand(40, 2))  # position 1: member 3


def test_forward_shapes(trained):
    ens = trained.model
    ens.set_propagation_method(None)
    assert ens.forward(torch.randn(30, 2))[0].shape == (4, 30, 2)
    assert ens.forward(torch.randn(4, 30, 2))[0].shape == (4, 30, 2)
    ens.set_propagation_method("random_model")
    assert ens.forward(torch.randn(30, 2))[0].shape == (30, 2)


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


def test_to_moves_the_model_and_everything_it_builds_later():
    ens = SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=SINDY, ensemble_size=2)
    state = ens.get_extra_state()
    state["members"][0][0] = [["mul"], ["const", 2.0], ["var", 1]]
    ens.to("meta")  # a device that exists on every machine
    assert ens.device == torch.device("meta")
    ens.set_extra_state(state)  # new expressions, as after a refit or a load: new constants
    assert ens.constants.device.type == "meta" and ens.guard.output_low.device.type == "meta"
    assert ens.sample_propagation_indices(5).device.type == "meta"


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
def test_runs_on_cuda_and_refits_there():
    model = make_model(ensemble_size=2, num_elites=1)
    train_round(model, make_buffer(60))
    x = torch.randn(50, 2)
    cpu = model.model.forward(x, use_propagation=False)[0]
    gpu = copy.deepcopy(model).to("cuda")
    torch.testing.assert_close(gpu.model.forward(x.cuda(), use_propagation=False)[0].cpu(), cpu, rtol=1e-5, atol=1e-6)
    gpu.device = torch.device("cuda")  # the wrapper's own device attribute
    train_round(gpu, make_buffer(80, seed=1))
    assert gpu.model.constants.device.type == "cuda"
    assert gpu.model.forward(x.cuda())[0].device.type == "cuda"


@pytest.mark.parametrize("target_is_delta, no_delta_list, expected", [
    (True, [], ["x + 10.0", "v + 11.0"]),
    (True, [1], ["x + 10.0", "11.0"]),
    (False, [], ["10.0", "11.0"]),
])
def test_equations_know_which_outputs_are_deltas(target_is_delta, no_delta_list, expected):
    ens = _constant_members(SymbolicEnsemble(in_size=3, out_size=2, device="cpu", regressor=TINY_OPERON,
                                             ensemble_size=2, variables=dict(
                                                 learned_rewards=False, obs_names=["x", "v"], act_names=["f"],
                                                 target_is_delta=target_is_delta, no_delta_list=no_delta_list)),
                            [1, 0])
    eqs = ens.equations()  # the best elite, member 1: constants 10 and 11
    assert [str(e.lhs) for e in eqs] == ["x'", "v'"]
    assert [str(e.rhs) for e in eqs] == [str(sympy.sympify(t, locals={"x": sympy.Symbol("x", real=True), "v": sympy.Symbol("v", real=True)})) for t in expected]


def test_processed_observations_are_named_as_what_they_are():
    ens = SymbolicEnsemble(in_size=4, out_size=2, device="cpu", regressor=TINY_OPERON, ensemble_size=1,
                           variables=dict(learned_rewards=False, obs_names=["x", "v"], obs_process_fn="mbrl.env.some_fn"))
    state = ens.get_extra_state()
    state["members"] = [[[["var", 2]], [["var", 3]]]]
    ens.set_extra_state(state)
    assert [str(e) for e in ens.equations()] == ["Eq(x', u_2 + x)", "Eq(v', u_3 + v)"]


def test_equations_are_next_state_equations_in_raw_variables(trained):
    eqs = trained.model.equations()
    assert [str(e.lhs) for e in eqs] == ["s'", "reward"]
    s, a = sympy.symbols("s a", real=True)
    for s_v, a_v in [(0.3, 0.5), (-1.7, -0.9), (4.0, 1.0)]:  # (4, 1) is far outside the data
        assert float(eqs[0].rhs.subs({s: s_v, a: a_v})) == pytest.approx(s_v + a_v, abs=1e-3)
    x = torch.tensor([[0.3, 0.5]])
    member = trained.model.elite_models[0]
    reward = trained.model.forward(x, use_propagation=False)[0][member, 0, 1].detach()
    assert float(eqs[1].rhs.subs({s: 0.3, a: 0.5})) == pytest.approx(float(reward), rel=1e-5, abs=1e-6)


def test_save_writes_model_and_equations_and_load_is_identical(trained, tmp_path):
    tmp_path = tmp_path / "a" / "new" / "folder"  # save creates it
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


def test_equations_json_holds_each_outputs_candidates(trained, tmp_path):
    trained.save(tmp_path)
    report = json.loads((tmp_path / "equations.json").read_text())
    member = report["members"][trained.model.elite_models[0]]
    for lhs, equation in member["equations"].items():
        front = member["fronts"][lhs]
        assert [c["size"] for c in front] == sorted(c["size"] for c in front)
        assert equation in [c["equation"] for c in front]  # the selected one is a candidate


def test_a_version_1_file_without_candidates_still_loads(trained, tmp_path):
    trained.save(tmp_path)
    doc = json.loads((tmp_path / MODEL_FNAME).read_text())
    doc["version"] = 1
    del doc["fronts"]
    (tmp_path / MODEL_FNAME).write_text(json.dumps(doc))
    fresh = make_model(ensemble_size=4)
    fresh.load(tmp_path)
    x = torch.randn(9, 2)
    assert torch.equal(fresh.model.forward(x, use_propagation=False)[0], trained.model.forward(x, use_propagation=False)[0])
    assert fresh.model.fronts == []


def test_create_one_dim_tr_model_loads_a_saved_model(trained, tmp_path):
    trained.save(tmp_path)
    cfg = omegaconf.OmegaConf.create({
        "dynamics_model": {"_target_": "mbrl_symbolic.SymbolicEnsemble", "_recursive_": False,
                           "device": "cpu", "ensemble_size": 4, "regressor": TINY_OPERON,
                           "variables": {"obs_names": ["s"], "act_names": ["a"]}},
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
    (lambda text: text.replace('"version": 3', '"version": 99'), "version 99"),
    (lambda text: text.replace('"fronts": [', '"fronts": [[], '), "fronts must be"),
    (lambda text: text.replace('"se": ', '"se": "1e-3", "x": ', 1), "front entry"),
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
    ens.guard.nonfinite_outputs.zero_()
    x = torch.tensor([[1.0, 1.0], [-2.0, 0.5]])
    out = ens.forward(x, use_propagation=False)[0]
    torch.testing.assert_close(out, ens.guard.output_fallback.float().expand(4, 2, 2))
    assert int(ens.guard.nonfinite_outputs) == 4 * 2 * 2


@pytest.mark.parametrize("kwargs, message", [
    ({"ensemble_size": 0}, "ensemble_size must be an integer >= 1"),
    ({"propagation_method": "ts_inf"}, "propagation_method='ts_inf'"),
    ({"regressor": dict(TINY_OPERON, allowed_symbols="add,mul,frobnicate")}, "unknown symbol.*frobnicate"),
    ({"out_size": 5}, "do not describe"),
    ({"variables": {"obs_names": ["s", "t"]}}, "obs_names must list 1"),
    ({"variables": {"obs_names": ["s"], "act_names": ["s"]}}, "must not share a name"),
    ({"budget": {"fit_time_limit": -1}}, r"budget.fit_time_limit must be a number > 0 or null"),
    ({"selection": {"rule": "bogus"}}, r"selection.*bogus.*one_se, paired_se, best, bic, mdl"),
    ({"budget": {"search_rowz": 3}}, r"budget.*search_rowz"),
])
def test_bad_configuration_is_explained(kwargs, message):
    args = dict(in_size=2, out_size=2, device="cpu", regressor=TINY_OPERON)
    args.update(kwargs)
    with pytest.raises(ConfigError, match=message):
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
    assert model.model.dropped_rows == 2 * 2  # both bad rows, in both members' samples
    # The laws themselves, not the guard, are finite, and their band comes from the finite targets only.
    assert np.isfinite(model.model.predict(np.random.default_rng(0).uniform(-1, 1, (8, 2)), clip=False)).all()
    assert np.isfinite(model.model.guard.output_high.numpy()).all() and model.model.guard.output_high.abs().max() < 1e3


def test_constant_targets_and_a_single_transition_fit_without_search():
    CountingSINDy.fits = 0
    ens = SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=COUNTING, ensemble_size=2)
    x = torch.randn(2, 1, 2)
    ens.update(x, target=torch.ones(2, 1, 2))
    out = ens.forward(torch.randn(3, 2), use_propagation=False)[0]
    torch.testing.assert_close(out, torch.ones(2, 3, 2))
    assert CountingSINDy.fits == 0
