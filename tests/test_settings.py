"""The typed settings: one definition per knob (the user guide's table is generated from it), groups built from
dataclasses, mappings or Hydra nodes alike, and the public fit/predict seam."""
import re
from pathlib import Path

import numpy as np
import omegaconf
import pytest
import torch

from conftest import TINY_OPERON
from mbrl_symbolic import ConfigError, SymbolicEnsemble, settings
from mbrl_symbolic.backends import BACKENDS, make_backend
from mbrl_symbolic.config import refuse_release_01_keys
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.fitting import FitSettings
from mbrl_symbolic.fitting.noise_model import fit_noise
from mbrl_symbolic.front import FrontEntry, select_from_front
from mbrl_symbolic.regressors import OperonRegressor

GUIDE = Path(__file__).parents[1] / "docs" / "guide.md"


def test_the_guides_configuration_table_is_generated_from_the_settings():
    block = re.search(r"<!-- settings table -->\n(.*?)<!-- end of settings table -->", GUIDE.read_text(), re.S)
    assert block, "docs/guide.md lacks the generated settings table"
    assert block.group(1) == settings.markdown_table(), (
        "docs/guide.md's settings table is stale: replace it with the output of `python -m mbrl_symbolic.settings`")


def test_every_knob_is_documented_and_every_choice_is_served():
    for group, cls in settings.GROUPS.items():
        assert cls.__doc__ and all(f.metadata.get("doc") for f in settings.fields(cls)), group
    # Each choice of the schema builds its backend, and each backend is a choice.
    assert set(BACKENDS) == {b.value for b in settings.FitBackendName}
    for name in BACKENDS:
        assert type(make_backend(name)) is BACKENDS[name]


def _rows(n=120, seed=0):
    x = np.random.default_rng(seed).uniform(-1, 1, (n, 2))
    return x, np.stack([0.5 * x[:, 1], x[:, 0] * x[:, 1]], axis=1)


def test_groups_from_dataclasses_mappings_and_defaults_give_the_same_model():
    x, y = _rows()
    members = []
    hydra_node = omegaconf.OmegaConf.merge(omegaconf.OmegaConf.structured(settings.SelectionConfig), {"rule": "best"})
    for selection in (settings.SelectionConfig(rule="best"), {"rule": "best"}, hydra_node):
        ens = SymbolicEnsemble(2, 2, "cpu", TINY_OPERON, ensemble_size=2, selection=selection)
        assert ens.groups.selection.rule is settings.SelectionRule.best and ens.groups.reuse.tolerance == 1.0
        members.append(ens.fit(x, y).get_extra_state()["members"])
    assert members[0] == members[1] == members[2]
    defaults = SymbolicEnsemble(2, 2, "cpu", TINY_OPERON, ensemble_size=2).groups
    assert defaults == SymbolicEnsemble(2, 2, "cpu", TINY_OPERON, ensemble_size=2,
                                        **{name: cls() for name, cls in settings.GROUPS.items()}).groups


def test_fit_and_predict_need_no_trainer_and_match_the_trainer_path():
    x, y = _rows()
    fitted = SymbolicEnsemble(2, 2, "cpu", TINY_OPERON, ensemble_size=2, seed=3).fit(x, y)
    pred = fitted.predict(x)
    assert pred.shape == (2, 120, 2) and pred.dtype == np.float64
    assert (((pred - y) ** 2).mean(axis=1) < 1e-2 * y.var(axis=0)).all()
    trained = SymbolicEnsemble(2, 2, "cpu", TINY_OPERON, ensemble_size=2, seed=3)
    trained.update(torch.as_tensor(x).expand(2, *x.shape), target=torch.as_tensor(y).expand(2, *y.shape))
    out = trained.forward(torch.as_tensor(x), use_propagation=False)[0]  # MBRL-lib's path: forward calls fit
    np.testing.assert_array_equal(out.detach().numpy(), pred)
    assert trained.get_extra_state()["members"] == fitted.get_extra_state()["members"]


def test_predict_refuses_what_it_cannot_read():
    ens = SymbolicEnsemble(2, 2, "cpu", TINY_OPERON, ensemble_size=1)
    with pytest.raises(ValueError, match=r"input must be \(B, 2\)"):
        ens.predict(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="target must have shape"):
        ens.fit(np.zeros((3, 2)), np.zeros((4, 2)))


def test_release_0_1_names_are_refused_with_the_key_that_replaced_each():
    with pytest.raises(ConfigError) as error:
        refuse_release_01_keys({"symbolic_model_selection": "bic", "symbolic_pole_margin": 0.2,
                                         "symbolic_max_evaluations": 10, "env": "toy_1d"})
    assert "overrides.symbolic_model_selection was removed in mbrl-symbolic 1.0: set dynamics_model.selection.rule" \
        in str(error.value)
    assert "set dynamics_model.regressor.max_evaluations" in str(error.value)
    assert "overrides.symbolic_pole_margin was removed in mbrl-symbolic 1.0: the check that a law is defined" in str(error.value)
    refuse_release_01_keys({"env": "toy_1d", "trial_length": 10})  # MBRL-lib's own keys pass


@pytest.mark.parametrize("rule", ["paired-se", "typo"])
def test_an_unknown_selection_rule_is_refused_where_the_scripts_call_it_too(rule):
    front = [FrontEntry(Expression.constant(0.0, 1), 1, 0.1, 0.01), FrontEntry(Expression.constant(1.0, 1), 1, 0.2, 0.01)]
    with pytest.raises(ValueError, match=f"unknown selection rule '{rule}'"):
        select_from_front(front, rule)
    with pytest.raises(ValueError, match="unknown noise model 'typo'"):
        fit_noise("typo", np.zeros((10, 1)), np.ones(10), None, None, 1e-12)


def test_the_fit_settings_of_a_direct_caller_are_the_shipped_models():
    direct = FitSettings(regressor=omegaconf.OmegaConf.create(TINY_OPERON))
    model = SymbolicEnsemble(3, 2, "cpu", TINY_OPERON, variables={"learned_rewards": False}).settings
    for group in ("budget", "selection", "reuse", "noise"):
        assert getattr(direct, group) == getattr(model, group), group
    fields = ("pool", "refit_candidates", "shell_fraction", "reward_over_next_state", "threads")
    assert all(getattr(direct, f) == getattr(model, f) for f in fields)


def test_the_composed_node_has_at_most_25_keys_outside_the_regressor_and_residual_nodes():
    cfg = omegaconf.OmegaConf.structured(settings.SymbolicEnsembleConfig)
    keys = [f"{g}.{k}" for g in settings.GROUPS for k in cfg[g]]
    keys += [k for k in cfg if k not in settings.GROUPS and k not in ("regressor", "residual", "_target_", "_recursive_")]
    assert len(keys) <= 25, keys


def test_by_default_the_equations_depend_on_the_seed_and_the_data_not_on_the_clock():
    from test_hydra import plugin_cfg

    for overrides in ("pets_toy_1d", "pets_cartpole"):
        node = plugin_cfg(f"overrides={overrides}").dynamics_model
        # No search stops at a wall time; the round's safety net sits far above any round measured.
        assert node.regressor.get("max_time") is None and node.budget.fit_time_limit >= 3600
        assert node.regressor.n_threads is None  # the cores, as the backend shares them
    assert OperonRegressor().max_time is None


def test_concurrency_follows_the_machines_cores():
    assert SymbolicEnsemble(2, 2, "cpu", TINY_OPERON).settings.threads == settings.cpu_count()
    for name in ("processes", "ray"):  # fits side by side: one thread each, one fit per core
        assert SymbolicEnsemble(2, 2, "cpu", TINY_OPERON, backend={"name": name}).settings.threads == 1
    assert make_backend("processes").n_jobs == settings.cpu_count()
