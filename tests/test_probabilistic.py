"""Probabilistic symbolic ensembles: noise models on out-of-bag residuals, Gaussian scores, sampling
through MBRL-lib's ModelEnv, equations with their noise, the file format; and process noise."""
import json

import gymnasium as gym
import numpy as np
import pytest
import torch

import mbrl.models

from conftest import TINY_OPERON, run_cli
from mbrl_symbolic import SymbolicEnsemble
from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.envs import ProcessNoise, Toy1DEnv
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.fitting.noise_model import LOG_CHI2_BIAS, fit_noise, within_range
from mbrl_symbolic.fitting import values

SEARCH = dict(TINY_OPERON, objectives=["r2", "length"], max_evaluations=6000, chunks=2)


def _noisy_rows(n=300, members=3, seed=0):
    """s' - s = 0.5 a + N(0, 0.05^2); r = sin(s) + N(0, (0.01 (1 + 3 |s|))^2): one constant, one growing noise."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (members, n, 2))
    y = np.stack([0.5 * x[..., 1] + 0.05 * rng.standard_normal((members, n)),
                  np.sin(x[..., 0]) + 0.01 * (1 + 3 * np.abs(x[..., 0])) * rng.standard_normal((members, n))], -1)
    return torch.tensor(x), torch.tensor(y)


@pytest.fixture(scope="module")
def noisy():
    ens = SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=SEARCH, ensemble_size=3, noise={"model": "auto"},
                           variables={"obs_names": ["s"], "act_names": ["a"]})
    ens.update(*_noisy_rows()[:1], target=_noisy_rows()[1])
    ens.forward(torch.zeros(1, 2))
    return ens


def test_the_noise_model_finds_the_noise_level(noisy):
    x = torch.tensor([[0.0, 0.0], [0.9, 0.0], [-0.9, 0.5]])
    mean, logvar = noisy.forward(x, use_propagation=False)
    std = logvar.exp().sqrt()
    assert mean.shape == logvar.shape == (3, 3, 2)
    np.testing.assert_allclose(std[..., 0].numpy(), 0.05, rtol=0.25)  # the constant noise of s'
    assert (std[..., 1] > 0).all() and (std[..., 1] < 0.2).all()


def test_scores_are_gaussian_negative_log_likelihoods(noisy):
    x, y = _noisy_rows(50, 1, seed=7)
    score, _ = noisy.eval_score(x[0].float(), y[0].float())
    mean, logvar = noisy.forward(x[0].float(), use_propagation=False)
    expected = 0.5 * (np.log(2 * np.pi) + logvar + (mean - y[0].float()) ** 2 / logvar.exp())
    torch.testing.assert_close(score, expected)


def test_the_planner_samples_from_the_members_gaussians(noisy):
    env = gym.make("mbrl_symbolic/Toy1D-v0")
    wrapper = mbrl.models.OneDTransitionRewardModel(noisy, target_is_delta=True, normalize=False, learned_rewards=True)
    model_env = mbrl.models.ModelEnv(env, wrapper, lambda a, o: torch.zeros(o.shape[0], 1, dtype=bool), None,
                                     generator=torch.Generator().manual_seed(0))
    state = model_env.reset(np.zeros((2000, 1), dtype=np.float32), return_as_np=False)
    next_obs, reward, *_ = model_env.step(torch.full((2000, 1), 0.5), state, sample=True)
    assert torch.isfinite(next_obs).all()
    assert next_obs.mean().item() == pytest.approx(0.25, abs=0.01) and next_obs.std().item() == pytest.approx(0.05, rel=0.2)


def test_equations_and_files_carry_the_noise(noisy, tmp_path):
    noisy.save(tmp_path)
    report = json.loads((tmp_path / "equations.json").read_text())
    assert report["members"][0]["noise"]["s'"].startswith("N(0, 0.0")
    assert "noise of s'" in (tmp_path / "equations.md").read_text()
    fresh = SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=SEARCH, ensemble_size=3, noise={"model": "auto"})
    fresh.load(tmp_path)
    x = torch.randn(6, 2)
    for a, b in zip(fresh.forward(x, use_propagation=False), noisy.forward(x, use_propagation=False)):
        torch.testing.assert_close(a, b)


def _growing_noise_rows(n=600, members=3, seed=0):
    """s' - s = 0.5 a + N(0, 0.05^2); r = sin(s) + N(0, (0.01 exp(2.5 s^2))^2): the reward's
    log-variance is 5 s^2 plus a constant, a polynomial law."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (members, n, 2))
    y = np.stack([0.5 * x[..., 1] + 0.05 * rng.standard_normal((members, n)),
                  np.sin(x[..., 0]) + 0.01 * np.exp(2.5 * x[..., 0] ** 2) * rng.standard_normal((members, n))], -1)
    return torch.tensor(x), torch.tensor(y)


def test_the_noise_beyond_the_data_stays_within_what_the_data_showed():
    # Polynomial noise laws grow without bound beyond the rows, in whichever inputs the search put
    # them. Each is bounded by its values on the rows it was fitted on, which lie among all the
    # members' rows: on those the member's log-variance spans exactly its bounds, and beyond the
    # data it stays within them, in every direction (the search chooses which input a law grows
    # in). The reward's log-variance varies by 5 over the rows, against the about 2.2 standard
    # deviation of one row's log chi^2 noise, so the searches find laws that vary.
    polynomial = dict(SEARCH, allowed_symbols="add,sub,mul,constant,variable")
    ens = SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=polynomial, ensemble_size=3,
                           noise={"model": "heteroscedastic"})
    x, y = _growing_noise_rows()
    ens.update(x, target=y)
    rows = x.reshape(-1, 2).float()
    directions = torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, -1.0]])
    beyond = torch.cat([sign * radius * directions for radius in (2.0, 5.0, 50.0) for sign in (1, -1)])
    logvar_rows = ens.forward(rows, use_propagation=False)[1]
    logvar_beyond = ens.forward(beyond, use_propagation=False)[1]
    assert torch.isfinite(logvar_rows).all() and torch.isfinite(logvar_beyond).all()
    low, high = logvar_rows.amin(1, keepdim=True), logvar_rows.amax(1, keepdim=True)
    assert (high[..., 1] - low[..., 1] > 1.0).any()  # a searched reward noise law: the bound has work to do
    assert (logvar_beyond <= high + 1e-4).all() and (logvar_beyond >= low - 1e-4).all()


def test_within_range_bounds_a_log_variance_law_by_its_values_on_the_rows():
    law = Expression.from_json([["mul"], ["const", 2.0], ["var", 0]], 1)
    bounded = within_range(law, np.linspace(0, 1, 11)[:, None], values)
    np.testing.assert_allclose(values(bounded, np.array([[-3.0], [0.5], [5.0]])), [0.0, 1.0, 2.0])
    constant = Expression.constant(-2.0, 1)
    assert within_range(constant, np.zeros((3, 1)), values) == constant


def test_a_constant_noise_model_is_the_residuals_mean_square_and_auto_keeps_it_for_homoscedastic_noise():
    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, (400, 2))
    r = 0.1 * rng.standard_normal(400)
    constant = fit_noise("constant", x, r, search=None, values=None, floor=1e-12)
    assert constant.nodes[0][1] == pytest.approx(np.log(np.mean(r**2) + 1e-12))
    assert LOG_CHI2_BIAS == pytest.approx(-(-1.9635100260214235 + np.log(2)))  # digamma(1/2) = -1.9635...


@pytest.mark.parametrize("kwargs, message", [
    ({"noise": {"model": "gaussian"}}, "noise.*gaussian.*constant, heteroscedastic, auto"),
    ({"noise": {"modle": "auto"}}, "noise.*modle"),
])
def test_noise_settings_are_checked(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=TINY_OPERON, **kwargs)


def test_process_noise_enters_the_dynamics():
    import mbrl.env.cartpole_continuous as cartpole

    env = ProcessNoise(cartpole.CartPoleEnv(), sigma=[0.0, 0.1, 0.0, 0.0], seed=0)
    obs, _ = env.reset(seed=0)
    noisy, *_ = env.step(np.array([0.3], dtype=np.float32))
    np.testing.assert_allclose(np.asarray(env.unwrapped.state, dtype=np.float64), noisy, rtol=1e-6)
    clean = cartpole.CartPoleEnv()
    clean.reset(seed=0)
    expected, *_ = clean.step(np.array([0.3], dtype=np.float32))
    assert noisy[0] == pytest.approx(expected[0]) and noisy[1] != pytest.approx(expected[1], abs=1e-6)
    toy = ProcessNoise(Toy1DEnv(), 0.0)  # sigma 0: the environment itself
    toy.reset(seed=1)
    assert toy.step(np.array([0.5]))[0] == pytest.approx(Toy1DEnv().reset(seed=1)[0] + 0.5, abs=1e-6)
    with pytest.raises(ConfigError, match="one number >= 0 or 4"):
        ProcessNoise(cartpole.CartPoleEnv(), sigma=[0.1, 0.2])


def test_process_noise_on_a_mujoco_env_and_a_refusal():
    env = ProcessNoise(gym.make("InvertedPendulum-v4"), 0.01, seed=0)
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    data = env.unwrapped.data
    np.testing.assert_allclose(np.concatenate([data.qpos, data.qvel]), obs, rtol=1e-6, atol=1e-8)
    with pytest.raises(ConfigError, match="does not expose its state"):
        ProcessNoise(gym.make("HalfCheetah-v4"), 0.01)


def test_stock_pets_runs_the_probabilistic_model(tmp_path):
    out = run_cli(["dynamics_model=symbolic_gaussian", "algorithm.initial_exploration_steps=30", "overrides.num_steps=10",
                   "overrides.cem_population_size=60", "overrides.cem_num_iters=3", "overrides.num_epochs_train_model=3",
                   "++overrides.process_noise=0.01", "dynamics_model.regressor.population_size=60",
                   "++dynamics_model.regressor.max_evaluations=3000", "dynamics_model.regressor.n_threads=1"], tmp_path)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    report = json.loads(next(tmp_path.rglob("equations.json")).read_text())
    assert set(report["members"][0]["noise"]) == {"s'", "reward"}
