"""The typed settings: one definition per knob (README is generated from it), groups built from
dataclasses, mappings or Hydra nodes alike, and the public fit/predict seam."""
import re
from pathlib import Path

import numpy as np
import omegaconf
import pytest
import torch

from conftest import TINY_OPERON
from mbrl_symbolic import ConfigError, SymbolicEnsemble, settings
from mbrl_symbolic.backends import BACKENDS
from mbrl_symbolic.evaluation import EVALUATORS
from mbrl_symbolic.fitting.noise_model import NOISE_MODELS
from mbrl_symbolic.front import SELECTION_RULES

README = Path(__file__).parents[1] / "README.md"


def test_readme_configuration_table_is_generated_from_the_settings():
    block = re.search(r"<!-- settings table -->\n(.*?)<!-- end of settings table -->", README.read_text(), re.S)
    assert block, "README.md lacks the generated settings table"
    assert block.group(1) == settings.markdown_table(), (
        "README's settings table is stale: replace it with the output of `python -m mbrl_symbolic.settings`")


def test_every_knob_is_documented_and_every_choice_is_served():
    for group, cls in settings.GROUPS.items():
        assert cls.__doc__ and all(f.metadata.get("doc") for f in settings.fields(cls)), group
    assert set(BACKENDS) == {b.value for b in settings.FitBackendName}
    assert set(EVALUATORS) == {e.value for e in settings.EvaluatorName}
    assert SELECTION_RULES == tuple(r.value for r in settings.SelectionRule)
    assert NOISE_MODELS == tuple(n.value for n in settings.NoiseModel)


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


def test_deprecated_aliases_apply_under_set_keys_and_bad_ones_name_what_the_user_typed():
    with pytest.warns(DeprecationWarning, match="overrides.symbolic_pole_margin is deprecated"):
        ens = SymbolicEnsemble(2, 2, "cpu", TINY_OPERON, selection={"rule": "best"},
                               deprecated_overrides={"symbolic_model_selection": "bic", "symbolic_pole_margin": 0.2})
    assert ens.groups.selection.rule is settings.SelectionRule.best and ens.groups.selection.pole_margin == 0.2
    with pytest.warns(DeprecationWarning), pytest.raises(
            ConfigError, match=r"overrides.symbolic_model_selection \(deprecated, now dynamics_model.selection.rule\): "
                               r"Invalid value 'bogus'"):
        SymbolicEnsemble(2, 2, "cpu", TINY_OPERON, deprecated_overrides={"symbolic_model_selection": "bogus"})
