"""Hydra composition through the search-path plugin, from the installed package: every group
option the plugin ships, MBRL-lib's own main.yaml, and the stock groups it repairs."""
from pathlib import Path

import hydra
import omegaconf
import pytest
import torch
from hydra import compose, initialize, initialize_config_dir

import mbrl.planning
import mbrl.util.common
import mbrl.util.env

from mbrl_symbolic import SymbolicEnsemble
from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.config import register_resolvers, validate

CONF = Path(__import__("mbrl_symbolic").__file__).parent / "conf"
MBRL_CONF = Path(mbrl.__file__).parent / "examples" / "conf"
register_resolvers()

GROUP_OPTIONS = sorted(
    (group.name, option.stem)
    for group in CONF.iterdir() if group.is_dir()
    for option in group.glob("*.yaml")
)


def plugin_cfg(*overrides: str) -> omegaconf.DictConfig:
    with initialize(version_base="1.1", config_path=None):
        return compose("mbrl_symbolic", overrides=["device=cpu", *overrides])


def mbrl_main_cfg(*overrides: str) -> omegaconf.DictConfig:
    with initialize_config_dir(version_base="1.1", config_dir=str(MBRL_CONF)):
        return compose("main", overrides=["device=cpu", *overrides])


def build_pets_parts(cfg: omegaconf.DictConfig):
    """What pets.train builds first: env, model wrapper, and the planning agent."""
    env, term_fn, reward_fn = mbrl.util.env.EnvHandler.make_env(cfg)
    model = mbrl.util.common.create_one_dim_tr_model(cfg, env.observation_space.shape, env.action_space.shape)
    model_env = mbrl.models.ModelEnv(env, model, term_fn, reward_fn, generator=torch.Generator())
    agent = mbrl.planning.create_trajectory_optim_agent_for_model(
        model_env, cfg.algorithm.agent, num_particles=cfg.algorithm.num_particles)
    return env, model, agent


# What each shipped option selects, by values that tell it from the other options of its group.
SELECTS = {
    ("action_optimizer", "cem"): {"action_optimizer._target_": "mbrl.planning.CEMOptimizer"},
    ("action_optimizer", "icem"): {"action_optimizer._target_": "mbrl.planning.ICEMOptimizer"},
    ("action_optimizer", "mppi"): {"action_optimizer._target_": "mbrl.planning.MPPIOptimizer"},
    ("algorithm", "pets"): {"algorithm.name": "pets", "algorithm.agent._recursive_": False},
    ("algorithm", "mbpo"): {"algorithm.name": "mbpo", "algorithm.agent._target_": "mbrl.third_party.pytorch_sac_pranz24.sac.SAC"},
    ("dynamics_model", "basic_ensemble"): {"dynamics_model._target_": "mbrl.models.BasicEnsemble",
                                           "dynamics_model.member_cfg._recursive_": False},
    ("dynamics_model", "gaussian_mlp"): {"dynamics_model._target_": "mbrl.models.GaussianMLP",
                                         "dynamics_model.ensemble_size": 1, "dynamics_model._recursive_": False},
    ("dynamics_model", "gaussian_mlp_ensemble"): {"dynamics_model._target_": "mbrl.models.GaussianMLP",
                                                  "dynamics_model.ensemble_size": 7,
                                                  "dynamics_model.deterministic": False},
    ("dynamics_model", "mlp"): {"dynamics_model._target_": "mbrl.models.GaussianMLP",
                                "dynamics_model.deterministic": True, "dynamics_model.num_layers": 4},
    ("dynamics_model", "symbolic"): {"dynamics_model._target_": "mbrl_symbolic.SymbolicEnsemble",
                                     "dynamics_model.regressor._target_": "mbrl_symbolic.regressors.OperonRegressor"},
    ("dynamics_model", "symbolic_gaussian"): {"dynamics_model._target_": "mbrl_symbolic.SymbolicEnsemble",
                                              "dynamics_model.noise.model": "auto"},
    ("dynamics_model", "sindy"): {"dynamics_model._target_": "mbrl_symbolic.SymbolicEnsemble",
                                  "dynamics_model.regressor._target_": "mbrl_symbolic.regressors.SINDyRegressor"},
    ("overrides", "pets_toy_1d"): {"overrides.env": "toy_1d", "overrides.env_cfg._target_": "mbrl_symbolic.envs.Toy1DEnv"},
    ("overrides", "pets_pendulum"): {"overrides.env": "gym___Pendulum-v1", "overrides.learned_rewards": True,
                                     "algorithm.initial_exploration_steps": 200},
    ("symbolic_regressor", "operon"): {"dynamics_model.regressor._target_": "mbrl_symbolic.regressors.OperonRegressor"},
    ("symbolic_regressor", "sindy"): {"dynamics_model.regressor._target_": "mbrl_symbolic.regressors.SINDyRegressor"},
    ("symbolic_regressor", "operon_paper"): {"dynamics_model.regressor.population_size": 5000,
                                             "dynamics_model.regressor.generations": 10000,
                                             "dynamics_model.regressor.optimizer_iterations": 5,
                                             "dynamics_model.regressor.allowed_symbols":
                                                 "add,sub,mul,div,constant,variable,sin,exp,abs"},
    ("symbolic_residual", "mlp"): {"dynamics_model.residual._target_": "mbrl_symbolic.residuals.MLPLearner"},
    ("symbolic_residual", "none"): {"dynamics_model.residual": None},
}


def test_every_shipped_option_is_tested():
    assert set(GROUP_OPTIONS) == set(SELECTS)


@pytest.mark.parametrize("group, option", GROUP_OPTIONS)
def test_every_group_option_composes_and_selects_what_it_names(group, option):
    extra = {
        # Options whose interpolations need a matching overrides file.
        ("action_optimizer", "icem"): ["overrides=pets_icem_cartpole"],
        ("action_optimizer", "mppi"): ["overrides=pets_mppi_halfcheetah"],
        ("algorithm", "mbpo"): ["overrides=mbpo_cartpole"],
    }.get((group, option), [])
    cfg = plugin_cfg(f"{group}={option}", *extra)
    node = {"symbolic_regressor": "dynamics_model.regressor", "symbolic_residual": "dynamics_model"}.get(group, group)
    node = omegaconf.OmegaConf.select(cfg, node)
    assert omegaconf.OmegaConf.to_container(node, resolve=True, throw_on_missing=False)  # interpolations resolve
    for key, value in SELECTS[(group, option)].items():
        assert omegaconf.OmegaConf.select(cfg, key) == value, key


def test_cli_defaults_are_symbolic_pets_on_toy_1d():
    cfg = plugin_cfg()
    assert cfg.dynamics_model._target_ == "mbrl_symbolic.SymbolicEnsemble"
    assert cfg.dynamics_model.regressor._target_ == "mbrl_symbolic.regressors.OperonRegressor"
    assert cfg.dynamics_model.regressor.allowed_symbols == "add,sub,mul,aq,constant,variable,sin,exp,abs"
    assert cfg.overrides.env == "toy_1d" and cfg.algorithm.initial_exploration_steps == 500
    assert cfg.overrides.cem_population_size == 1000 and cfg.overrides.planning_horizon == 3
    assert cfg.algorithm.normalize is False  # the ensemble standardises by itself


@pytest.mark.parametrize("overrides, obs, act", [
    (["overrides=pets_cartpole"], ["x", "x_dot", "theta", "theta_dot"], ["force"]),
    (["overrides=pets_inv_pendulum"], ["x", "theta", "x_dot", "theta_dot"], ["force"]),
    (["overrides=pets_toy_1d"], ["s"], ["a"]),
    (["overrides=pets_hopper"], [f"obs_{i}" for i in range(11)], [f"act_{i}" for i in range(3)]),  # no table entry
    (["overrides=pets_cartpole", "dynamics_model.variables.obs_names=[p,v,a,w]",
      "dynamics_model.variables.act_names=[u]"], ["p", "v", "a", "w"], ["u"]),
])
def test_equations_use_the_environments_variable_names(overrides, obs, act):
    cfg = mbrl_main_cfg("dynamics_model=symbolic", *overrides)
    env, model, _ = build_pets_parts(cfg)
    assert model.model.variables.observations == obs and model.model.variables.actions == act


def test_per_environment_settings_come_from_symbolic_overrides_and_the_command_line_wins(tmp_path):
    toy = plugin_cfg("overrides=pets_toy_1d").dynamics_model.regressor
    assert "exp" in toy.allowed_symbols and "exp" not in plugin_cfg("overrides=pets_cartpole").dynamics_model.regressor.allowed_symbols
    mine = plugin_cfg("overrides=pets_toy_1d", "dynamics_model.regressor.allowed_symbols='add,mul,constant,variable'")
    assert mine.dynamics_model.regressor.allowed_symbols == "add,mul,constant,variable"
    # Operon's per-environment keys reach neither another regressor nor a preset that states its own.
    assert "allowed_symbols" not in plugin_cfg("overrides=pets_toy_1d", "dynamics_model=sindy").dynamics_model.regressor
    # The paper's settings load their own per-environment files: on the toy, the paper's toy operators.
    paper = plugin_cfg("overrides=pets_toy_1d", "symbolic_regressor=operon_paper").dynamics_model.regressor
    assert paper.allowed_symbols == "add,sub,mul,div,constant,variable,sin,exp,abs"
    assert plugin_cfg("overrides=pets_cartpole", "symbolic_regressor=operon_paper"
                      ).dynamics_model.regressor.allowed_symbols == "add,sub,mul,div,sin,cos,pow,constant,variable"
    # A user's own file for the model's keys, on their search path.
    (tmp_path / "symbolic_overrides").mkdir()
    (tmp_path / "symbolic_overrides" / "pets_cartpole.yaml").write_text(
        "# @package dynamics_model\nreuse:\n  tolerance: 0.5\nselection:\n  rule: bic\nnoise:\n  model: constant\n")
    # Every regressor option loads its own folder of per-environment files.
    (tmp_path / "symbolic_overrides" / "sindy").mkdir()
    (tmp_path / "symbolic_overrides" / "sindy" / "pets_cartpole.yaml").write_text(
        "# @package dynamics_model.regressor\ndegree: 3\n")
    search = f"hydra.searchpath=[file://{tmp_path}]"
    cfg = plugin_cfg("overrides=pets_cartpole", search, "dynamics_model.selection.rule=best").dynamics_model
    assert cfg.reuse.tolerance == 0.5 and cfg.selection.rule == "best"
    assert plugin_cfg("overrides=pets_cartpole", search, "dynamics_model=sindy").dynamics_model.regressor.degree == 3
    # It comes after each option's own values: symbolic_gaussian's noise model too.
    assert plugin_cfg("overrides=pets_cartpole", search, "dynamics_model=symbolic_gaussian").dynamics_model.noise.model == "constant"
    assert plugin_cfg("overrides=pets_cartpole", "dynamics_model=symbolic_gaussian").dynamics_model.noise.model == "auto"
    assert plugin_cfg("overrides=pets_toy_1d", search).dynamics_model.reuse.tolerance == 1.0


@pytest.mark.parametrize("override, problem", [
    ("dynamics_model.selection.rule=bogus", "Invalid value 'bogus', expected one of [one_se, paired_se, best, bic, mdl]"),
    ("dynamics_model.budget.search_rowz=3", "dynamics_model.budget.search_rowz"),
    ("dynamics_model.budget.max_searches=two", "Value 'two' of type 'str' could not be converted to Integer"),
    ("dynamics_model.backend.n_jobs=2", "dynamics_model.backend.n_jobs"),
])
def test_hydra_checks_names_types_and_choices_against_the_structured_config(override, problem):
    with pytest.raises(hydra.errors.ConfigCompositionException) as error:
        plugin_cfg(override)
    assert problem in str(error.value) + str(error.value.__cause__)


def test_release_0_1_override_names_are_refused_naming_the_key_that_replaced_each():
    cfg = mbrl_main_cfg("dynamics_model=symbolic", "overrides=pets_toy_1d", "++overrides.symbolic_model_selection=best",
                        "++overrides.symbolic_population_size=77", "+overrides.obs_names=[p]")
    env, *_ = mbrl.util.env.EnvHandler.make_env(cfg)
    with pytest.raises(ConfigError) as error:
        validate(cfg, env)
    for old, new in (("symbolic_model_selection", "selection.rule"), ("symbolic_population_size", "regressor.population_size"),
                     ("obs_names", "variables.obs_names")):
        assert f"overrides.{old} was removed in mbrl-symbolic 1.0: set dynamics_model.{new}" in str(error.value)
    # MBRL-lib's own models do not read them: their runs are not refused.
    validate(mbrl_main_cfg("dynamics_model=mlp", "overrides=pets_toy_1d", "++overrides.symbolic_model_selection=best"),
             env)


def test_sindy_swaps_only_the_regressor():
    cfg = plugin_cfg("dynamics_model=sindy")
    assert cfg.dynamics_model._target_ == "mbrl_symbolic.SymbolicEnsemble"
    assert cfg.dynamics_model.regressor._target_ == "mbrl_symbolic.regressors.SINDyRegressor"
    assert "population_size" not in cfg.dynamics_model.regressor


def test_mbrl_main_yaml_sees_plugin_groups():
    cfg = mbrl_main_cfg("dynamics_model=symbolic", "overrides=pets_toy_1d")
    env, model, agent = build_pets_parts(cfg)
    assert isinstance(model.model, SymbolicEnsemble)
    assert model.model.variables.observations == ["s"] and model.num_elites == 3
    assert isinstance(agent.optimizer.optimizer, mbrl.planning.CEMOptimizer)


@pytest.mark.parametrize("dynamics_model", ["gaussian_mlp_ensemble", "mlp", "basic_ensemble", "symbolic", "sindy"])
@pytest.mark.parametrize("action_optimizer, overrides", [
    ("cem", "pets_cartpole"), ("icem", "pets_icem_cartpole"), ("mppi", "pets_cartpole")])
def test_stock_pets_groups_instantiate(dynamics_model, action_optimizer, overrides):
    # Small planning budgets: this checks wiring, not control quality.
    extra = ["overrides.cem_population_size=40", "overrides.planning_horizon=3", "algorithm.num_particles=35"]
    if action_optimizer == "mppi":  # pets_cartpole has no MPPI keys
        extra += ["+overrides.mppi_num_iters=2", "+overrides.mppi_gamma=0.9", "+overrides.mppi_population_size=40",
                  "+overrides.mppi_sigma=1.0", "+overrides.mppi_beta=0.9"]
    cfg = mbrl_main_cfg("algorithm=pets", f"overrides={overrides}", f"dynamics_model={dynamics_model}",
                        f"action_optimizer={action_optimizer}", *extra)
    env, model, agent = build_pets_parts(cfg)
    assert agent.optimizer.optimizer.__class__.__name__.lower().startswith(action_optimizer)
    obs, _ = env.reset(seed=0)
    action = agent.act(obs)  # plans through the (untrained) model with ModelEnv
    assert action.shape == env.action_space.shape
    assert env.action_space.contains(action.astype(env.action_space.dtype))


def test_mbpo_agent_instantiates():
    cfg = mbrl_main_cfg("algorithm=mbpo", "overrides=mbpo_cartpole", "dynamics_model=gaussian_mlp_ensemble")
    env, *_ = mbrl.util.env.EnvHandler.make_env(cfg)
    mbrl.planning.complete_agent_cfg(env, cfg.algorithm.agent)
    agent = hydra.utils.instantiate(cfg.algorithm.agent)
    assert agent.__class__.__name__ == "SAC"


def test_an_mlp_run_s_saved_model_reloads_through_mbrl_lib(tmp_path):
    # ModelTrainer stores the elites as numpy integers, which torch >= 2.6 refuses to unpickle by default.
    cfg = mbrl_main_cfg("algorithm=pets", "overrides=pets_cartpole", "dynamics_model=gaussian_mlp_ensemble")
    env, model, _ = build_pets_parts(cfg)
    buffer = mbrl.util.common.create_replay_buffer(cfg, env.observation_space.shape, env.action_space.shape)
    mbrl.util.common.rollout_agent_trajectories(env, 60, mbrl.planning.RandomAgent(env), {}, replay_buffer=buffer)
    mbrl.util.common.train_model_and_save_model_and_data(
        model, mbrl.models.ModelTrainer(model), cfg.overrides, buffer, work_dir=tmp_path)
    reloaded = mbrl.util.common.create_one_dim_tr_model(
        cfg, env.observation_space.shape, env.action_space.shape, model_dir=tmp_path)
    assert reloaded.model.elite_models == list(model.model.elite_models)
    saved = model.model.state_dict()
    assert all(torch.equal(v, saved[k]) for k, v in reloaded.model.state_dict().items())


def test_a_sweep_over_models_shrinks_the_symbolic_searches_only():
    tiny = ("++symbolic_search.population_size=60", "++symbolic_search.row_evaluations=5e5")
    regressor = plugin_cfg(*tiny).dynamics_model.regressor
    assert regressor.population_size == 60 and regressor.row_evaluations == 5e5
    assert plugin_cfg().dynamics_model.regressor.row_evaluations == 2e8
    assert "regressor" not in plugin_cfg("dynamics_model=mlp", *tiny).dynamics_model
    cfg = plugin_cfg("++symbolic_search.max_evaluations=3000")  # a key no search reads: refused, not ignored
    env, *_ = mbrl.util.env.EnvHandler.make_env(cfg)
    with pytest.raises(ConfigError, match="symbolic_search.max_evaluations: the symbolic searches read only"):
        validate(cfg, env)
