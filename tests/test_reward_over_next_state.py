"""A learned reward searched over the next observation (``variables.reward_over_next_state``): the
law over [obs, act, next obs], each member's own dynamics laws put in for the next observation, the
planner's reward that composition, and the law shown as the reader writes it."""
import json

import numpy as np
import pytest
import torch

import mbrl.models

from conftest import TINY_OPERON, toy_transitions
from mbrl_symbolic import SymbolicEnsemble
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.fitting import FitSettings, canonical_rows, compose_reward, fit_round, next_state_rows, values
from mbrl_symbolic.settings import ReuseConfig
from mbrl_symbolic.parsing import parse
from test_symbolic_ensemble import make_buffer, train_round


def test_the_composed_reward_is_the_law_at_each_members_next_observation():
    # Inputs (p, v, f); outputs: the change of p, the next v itself, the reward.
    law = parse("sin(p_next) + f*v_next - p", ["p", "v", "f", "p_next", "v_next"])
    dynamics = [parse("0.1*v", ["p", "v", "f"]), parse("v + 0.5*f - 0.2*p", ["p", "v", "f"])]
    delta = (True, False)
    x = np.random.default_rng(0).uniform(-2, 2, (50, 3))
    composed = compose_reward(law, dynamics, delta)
    assert composed.n_inputs == 3
    p_next, v_next = x[:, 0] + 0.1 * x[:, 1], x[:, 1] + 0.5 * x[:, 2] - 0.2 * x[:, 0]
    np.testing.assert_allclose(values(composed, x), np.sin(p_next) + x[:, 2] * v_next - x[:, 0], rtol=1e-12)
    # The rows a reward search sees hold the same next observation.
    y = np.stack([values(dynamics[0], x), values(dynamics[1], x)], axis=1)
    np.testing.assert_allclose(next_state_rows(x, y, delta)[:, 3:], np.stack([p_next, v_next], axis=1))
    over_inputs = parse("p*f", ["p", "v", "f"])
    assert compose_reward(over_inputs, dynamics, delta) == over_inputs


def _toy_round(reward_over_next_state, previous=None, reuse_tolerance=None):
    obs, act, next_obs, reward = toy_transitions(200, seed=3)
    x = np.concatenate([obs, act], axis=1).astype(np.float64)
    y = np.stack([(next_obs - obs)[:, 0], reward], axis=1).astype(np.float64)
    index = np.random.default_rng(0).integers(0, len(x), (3, len(x)))
    data = [canonical_rows(x[i], y[i]) for i in index]
    settings = FitSettings(regressor=TINY_OPERON, observations=1, delta=(True,), learned_reward=True,
                           reward_over_next_state=reward_over_next_state, reuse=ReuseConfig(tolerance=reuse_tolerance))
    return data, fit_round(data, settings, seed=0, round_index=0 if previous is None else 1, previous=previous)


def test_a_round_searches_the_reward_over_the_next_observation_and_composes_it():
    data, result = _toy_round(True)
    assert len(result.reward_laws) == 3
    for m, (law, (s_next_law, reward)) in enumerate(zip(result.reward_laws, result.members)):
        assert law.n_inputs == 3 and reward.n_inputs == 2
        x = data[m][0]
        predicted = np.concatenate([x, x[:, :1] + values(s_next_law, x)[:, None]], axis=1)
        np.testing.assert_allclose(values(reward, x), values(law, predicted), rtol=1e-9, atol=1e-12)
        # Every candidate is over the model's inputs too, so the model file stays as it was.
        assert all(entry.expression.n_inputs == 2 for entry in result.fronts[m][1])
        assert np.isfinite(result.beyond[m][1]) and np.isfinite(result.inside[m][1])
    _, plain = _toy_round(False)
    assert plain.reward_laws == [] and all(row[1].n_inputs == 2 for row in plain.members)


def test_a_reward_law_over_the_next_observation_is_reused_as_that_law_and_a_composed_one_is_not():
    _, first = _toy_round(True)
    laws = [[row[0], law] for row, law in zip(first.members, first.reward_laws)]
    _, second = _toy_round(True, previous=(laws, first.errors), reuse_tolerance=1e6)
    assert all(row[0] and row[1] for row in second.reused)
    def shape(law):  # kept laws have their constants refitted
        return [n if n[0] != "const" else "const" for n in law.nodes]

    assert [shape(law) for law in second.reward_laws] == [shape(law) for law in first.reward_laws]
    # As a loaded model file holds it, composed with last round's dynamics: searched again.
    _, third = _toy_round(True, previous=(first.members, first.errors), reuse_tolerance=1e6)
    assert all(row[0] for row in third.reused) and not any(row[1] for row in third.reused)


def _model(**variables):
    ensemble = SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=TINY_OPERON, ensemble_size=3,
                                variables={"obs_names": ["s"], "act_names": ["a"], **variables},
                                reuse={"tolerance": None})
    return mbrl.models.OneDTransitionRewardModel(ensemble, target_is_delta=True, normalize=False,
                                                 learned_rewards=True, num_elites=2)


def test_the_planner_scores_the_next_observation_each_member_predicts(tmp_path):
    model = _model()
    train_round(model, make_buffer(150))
    ensemble = model.model
    x = torch.rand(40, 2, dtype=torch.float64) * 4 - 2
    predicted = ensemble.predict(x, clip=False, residuals=False)  # the laws: a residual adds to the composed law
    for m, law in enumerate(ensemble.last_round.reward_laws):
        rows = np.concatenate([x.numpy(), x.numpy()[:, :1] + predicted[m, :, :1]], axis=1)
        np.testing.assert_allclose(predicted[m, :, 1], values(law, rows), rtol=1e-7, atol=1e-9)
    ensemble.save(tmp_path)
    member = json.loads((tmp_path / "equations.json").read_text())["members"][ensemble.elite_models[0]]
    assert "reward_law" in member
    markdown = (tmp_path / "equations.md").read_text()
    assert "the reward of the next observation" in markdown
    fresh = _model()
    fresh.model.load(tmp_path)  # the file holds the composed reward: the same predictions
    np.testing.assert_allclose(fresh.model.predict(x, clip=False, residuals=False), predicted, rtol=1e-12)
    np.testing.assert_allclose(fresh.model.predict(x, clip=False), ensemble.predict(x, clip=False), rtol=1e-12)


def test_the_reward_is_searched_over_the_inputs_without_raw_observations():
    model = _model(obs_process_fn="some.module.fn")
    assert not model.model.settings.reward_over_next
    assert _model().model.settings.reward_over_next
    train_round(model, make_buffer(60))
    assert model.model.last_round.reward_laws == []
    assert "reward_law" not in model.model.equation_report()["members"][0]


def test_expressions_of_the_wrong_width_are_not_composed():
    law = Expression((("var", 3),), 4)
    with pytest.raises(ValueError, match="cannot take 1 next-observation"):
        compose_reward(law, [Expression((("var", 0),), 2)], (True,))
