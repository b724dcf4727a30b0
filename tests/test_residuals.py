"""Residual members: a learned correction where a law leaves its rows unexplained, none where it
explains them, fading beyond the data, through every prediction path and the model file."""
import json

import mbrl.models
import mbrl.util.common
import numpy as np
import omegaconf
import pytest
import torch
from mbrl.util.replay_buffer import ReplayBuffer

from conftest import TINY_OPERON
from mbrl_symbolic import ModelFileError, SymbolicEnsemble
from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.persistence import MODEL_FNAME
from mbrl_symbolic.residuals import DEFAULT_LEARNER, MLPLearner, fit_residuals
from mbrl_symbolic.residuals.members import held_out_rows

# obs (x, v), action u. x' = 0.5 x + u is a short law; v' has a step at x = 0.3 that no operator of
# the search writes, so every law the search finds leaves rows unexplained around it.
EXACT = "0.5*obs_0 + act_0"
# Laws of at most 7 nodes cannot approximate the step closely either.
SHORT_LAWS = dict(TINY_OPERON, max_length=7)


def system(n, seed):
    x = np.random.default_rng(seed).uniform(-1, 1, (n, 3))
    return x, np.stack([0.5 * x[:, 0] + x[:, 2], 0.3 * x[:, 0] + (x[:, 0] > 0.3) + 0.2 * x[:, 1]], 1)


def make(residual=DEFAULT_LEARNER, **groups):
    return SymbolicEnsemble(3, 2, "cpu", SHORT_LAWS, ensemble_size=3, propagation_method="random_model",
                            variables=dict(learned_rewards=False, target_is_delta=False),
                            selection=dict(alternative_symbols=None), priors=dict(known_equations={"obs_0": EXACT}),
                            residual=residual, **groups)


@pytest.fixture(scope="module")
def kinked():
    torch.manual_seed(0)
    return make().fit(*system(600, 0))


def test_a_law_with_a_step_carries_a_residual_that_captures_it(kinked):
    keep = kinked._residuals.keep
    assert keep[:, 1].any() and not keep[:, 0].any()  # the known, exact law stays pure
    x, y = system(2000, 1)
    with_residual = ((kinked.predict(x) - y)[..., 1] ** 2).mean()
    laws_only = ((kinked.predict(x, residuals=False) - y)[..., 1] ** 2).mean()
    assert with_residual < 0.8 * laws_only


def test_mbrl_libs_trainer_fits_the_residual_inside_its_evaluation(tmp_path):
    # PETS' round: ModelTrainer collects batches, then evaluates under torch.no_grad, where the
    # first prediction fits the laws and trains the residual.
    wrapper = mbrl.models.OneDTransitionRewardModel(make(), target_is_delta=False, normalize=False,
                                                    learned_rewards=False, num_elites=2)
    buffer = ReplayBuffer(1500, (2,), (1,), rng=np.random.default_rng(0))
    x, y = system(1500, 0)
    for row, nxt in zip(x, y):
        buffer.add(row[:2].astype(np.float32), row[2:].astype(np.float32), nxt.astype(np.float32), 0.0, False, False)
    cfg = omegaconf.OmegaConf.create({"model_batch_size": 64, "validation_ratio": 0.2, "num_epochs_train_model": 2,
                                      "patience": 2})
    trainer = mbrl.models.ModelTrainer(wrapper, optim_lr=1e-3)
    mbrl.util.common.train_model_and_save_model_and_data(wrapper, trainer, cfg, buffer, work_dir=tmp_path)
    assert wrapper.model.residual_outputs() > 0
    assert "residual adds" in (tmp_path / "equations.md").read_text()


def test_the_residual_fades_beyond_the_data(kinked):
    far = np.array([[6.0, 0.0, 0.0], [0.0, -7.0, 0.5]])
    np.testing.assert_allclose(kinked.predict(far), kinked.predict(far, residuals=False), rtol=0, atol=1e-12)


def test_an_output_with_a_residual_stays_near_its_data_and_a_pure_law_may_extrapolate(kinked):
    y = system(600, 0)[1]
    low, high = y.min(axis=0), y.max(axis=0)
    margin = np.array([kinked.guard.margin, MLPLearner().band_margin])  # obs_0's law is exact, obs_1's a stand-in
    assert margin[0] > margin[1]
    np.testing.assert_allclose(kinked.guard.output_low.numpy(), low - margin * (high - low), rtol=1e-9)
    np.testing.assert_allclose(kinked.guard.output_high.numpy(), high + margin * (high - low), rtol=1e-9)
    far = kinked.predict(np.array([[40.0, 40.0, 1.0], [-40.0, -40.0, 1.0]]))
    assert (far[..., 1] >= low[1] - margin[1] * (high[1] - low[1]) - 1e-9).all()
    assert (far[..., 1] <= high[1] + margin[1] * (high[1] - low[1]) + 1e-9).all()
    np.testing.assert_allclose(far[..., 0], np.broadcast_to([21.0, -19.0], far.shape[:2]), rtol=1e-6)


def test_the_report_says_what_the_law_leaves(kinked, tmp_path):
    kinked.save(tmp_path)
    entry = json.loads((tmp_path / "equations.json").read_text())["members"][0]["explained"]
    assert entry["obs_0'"] == {"law": 1.0, "residual": False, "residual_adds": 0.0}
    assert "that the law explains" in (tmp_path / "equations.md").read_text()


def test_a_smooth_law_stays_pure():
    x = np.random.default_rng(2).uniform(-1, 1, (300, 3))
    y = np.stack([0.5 * x[:, 0] + x[:, 2], 0.9 * x[:, 1] - 0.2 * x[:, 0]], 1)
    model = make().fit(x, y)
    assert model.residual_outputs() == 0
    np.testing.assert_array_equal(model.predict(x), model.predict(x, residuals=False))


def test_every_prediction_path_adds_the_residual(kinked):
    x = torch.as_tensor(system(500, 3)[0])
    members = torch.as_tensor(kinked.predict(x))
    even = torch.arange(500) % len(kinked.elite_models)
    uneven = torch.where(torch.arange(500) < 400, 0, len(kinked.elite_models) - 1)  # groups padded; some empty
    kinked.propagation_method = "fixed_model"  # routes by the positions given (random_model draws its own)
    for positions in (even, uneven):
        for dtype, tol in ((torch.float64, 1e-9), (torch.float32, 1e-4)):  # the planner's calls are float32
            with torch.no_grad():
                mean, _ = kinked.forward(x.to(dtype), propagation_indices=positions)
            elites = torch.as_tensor(kinked.elite_models)[positions]
            expected = members[elites, torch.arange(500)]
            torch.testing.assert_close(mean.double(), expected, rtol=tol, atol=tol)
    kinked.propagation_method = "random_model"
    every, _ = kinked.forward(x, use_propagation=False)
    torch.testing.assert_close(every, members)


def test_a_model_file_with_residuals_loads_and_predicts_identically(kinked, tmp_path):
    kinked.save(tmp_path)
    loaded = make(residual=None)  # a file's residuals load into any model
    loaded.load(tmp_path)
    x = system(300, 4)[0]
    np.testing.assert_array_equal(loaded.predict(x), kinked.predict(x))
    assert loaded.residual_outputs() == kinked.residual_outputs() > 0
    restored = make(residual=None)
    restored.load_state_dict(kinked.state_dict())
    np.testing.assert_array_equal(restored.predict(x), kinked.predict(x))


@pytest.mark.parametrize("change, message", [
    (lambda r: r.update(keep=[[True]]), "keep must be 3 lists of 2 booleans"),
    (lambda r: r["function"]["weights"][0][0][0].__setitem__(0, "x"), "weights"),
    (lambda r: r["function"].update(kind="trees"), "kind 'mlp'"),
    (lambda r: r.update(low=[[0.0]]), "low"),
])
def test_a_broken_residual_in_a_model_file_is_refused(kinked, tmp_path, change, message):
    kinked.save(tmp_path)
    doc = json.loads((tmp_path / MODEL_FNAME).read_text())
    change(doc["residuals"])
    (tmp_path / MODEL_FNAME).write_text(json.dumps(doc))
    with pytest.raises(ModelFileError, match=message):
        make().load(tmp_path)


def test_held_out_rows_hold_out_every_copy_of_a_row():
    x = np.repeat(np.arange(50.0)[:, None], 3, axis=0)  # bootstrap rows repeat
    mask = held_out_rows(x, np.random.default_rng(0))
    held, trained = set(x[mask, 0]), set(x[~mask, 0])
    assert held and not held & trained and len(held) == 10


def test_too_few_rows_give_no_residual():
    x = np.random.default_rng(0).uniform(-1, 1, (20, 2))
    r = np.sign(x[:, :1])
    assert fit_residuals(MLPLearner(max_steps=10), [x], [r], [np.zeros_like(r)], 0, torch.device("cpu")) is None


MLP = "mbrl_symbolic.residuals.MLPLearner"


@pytest.mark.parametrize("residual, message", [
    ({"_target_": MLP, "hid_sizes": [16, 0]}, r"residual.hid_sizes\[1\] must be an integer"),
    ({"_target_": MLP, "hid_sizes": 16}, "residual.hid_sizes must be a non-empty list of widths"),
    ({"_target_": MLP, "min_gain": 1.5}, r"residual.min_gain must be a number in \[0, 1\]"),
    ({"_target_": MLP, "band_margin": -1}, r"residual.band_margin must be a number"),
    ({"_target_": MLP, "width": 3}, "residual: .*width"),
    ({"_target_": "mbrl_symbolic.regressors.SINDyRegressor"}, "must be a mbrl_symbolic.residuals.ResidualLearner"),
    ({"hid_sizes": [3]}, "needs a _target_"),
])
def test_bad_residual_settings_are_configuration_errors(residual, message):
    with pytest.raises(ConfigError, match=message):
        make(residual=residual)


def test_gaussian_members_carry_residuals_and_their_noise_is_what_both_leave(tmp_path):
    torch.manual_seed(0)
    gaussian = make(noise={"model": "constant"}).fit(*system(600, 0))
    laws_alone = make(residual=None, noise={"model": "constant"}).fit(*system(600, 0))
    keep = gaussian._residuals.keep.numpy()
    assert keep[:, 1].any() and not keep[:, 0].any()
    x = torch.as_tensor(system(300, 4)[0])
    with torch.no_grad():
        (_, with_residual), (_, law_only) = gaussian.forward(x, use_propagation=False), \
            laws_alone.forward(x, use_propagation=False)
    # The same searches (seeded alike): output 0's pure law has the same noise in both; output 1's
    # noise, fitted after its residual, is what the law and the residual leave, far below the law's.
    torch.testing.assert_close(with_residual[..., 0], law_only[..., 0])
    assert (with_residual[keep[:, 1], :, 1].exp() < 0.8 * law_only[keep[:, 1], :, 1].exp()).all()
    for method in ("random_model", "expectation"):  # PETS' propagation: the residual's mean, the noise's variance
        gaussian.propagation_method = method
        with torch.no_grad():
            mean, logvar = gaussian.forward(x.float())
        assert mean.shape == logvar.shape == (300, 2) and torch.isfinite(mean).all() and torch.isfinite(logvar).all()
    gaussian.propagation_method = "random_model"
    gaussian.save(tmp_path)
    loaded = make(residual=None, noise={"model": "constant"})
    loaded.load(tmp_path)
    with torch.no_grad():
        for a, b in zip(loaded.forward(x, use_propagation=False), gaussian.forward(x, use_propagation=False)):
            torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_the_shipped_node_is_the_learners_own_defaults():
    import inspect
    import yaml
    from pathlib import Path

    node = yaml.safe_load((Path(__file__).parents[1] / "conf" / "symbolic_residual" / "mlp.yaml").read_text())
    defaults = {k: list(p.default) if isinstance(p.default, tuple) else p.default
                for k, p in inspect.signature(MLPLearner).parameters.items()}
    assert node.pop("_target_") == MLP and node == defaults


def test_the_held_out_rows_choose_the_narrowest_width_within_tolerance():
    from mbrl_symbolic.residuals.mlp import WIDTH_TOLERANCE

    x, y = system(400, 3)
    # Members of 300 and 250 rows: rows left out for non-finite laws make them unequal.
    inputs, targets = [x[:300], x[150:]], [y[:300, 1:] - 0.3 * x[:300, :1], y[150:, 1:] - 0.3 * x[150:, :1]]
    rng = np.random.default_rng(0)
    masks = [held_out_rows(a, rng) for a in inputs]
    fits = {w: MLPLearner(hid_sizes=[w], max_steps=400).fit(inputs, targets, 5, validation=masks) for w in (2, 32)}

    def held_out_loss(fitted):  # what the learner stops and chooses on: standardised squared error
        f = fitted.function
        with torch.no_grad():
            return sum(float((((f.member(m, torch.as_tensor(a[h])) - torch.as_tensor(t[h])) / f.scale) ** 2).mean())
                       for m, (a, t, h) in enumerate(zip(inputs, targets, masks)))

    loss = {w: held_out_loss(f) for w, f in fits.items()}
    both = MLPLearner(hid_sizes=[32, 2], max_steps=400).fit(inputs, targets, 5, validation=masks)
    expected = 2 if loss[2] <= (1 + WIDTH_TOLERANCE) * min(loss.values()) else 32
    assert both.form == {"hid_size": expected} and both.steps == fits[expected].steps
    refit = MLPLearner(hid_sizes=[32, 2], max_steps=400).fit(inputs, targets, 5, like=both)
    assert refit.form == both.form and refit.steps == both.steps and refit.function.weights[0].shape[-1] == expected
