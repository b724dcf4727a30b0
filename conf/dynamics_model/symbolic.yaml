# @package _global_
# Symbolic-PETS: an ensemble of Operon expressions (mbrl_symbolic.SymbolicEnsemble). The keys, their
# types and defaults are defined and documented once, in mbrl_symbolic/settings.py (README,
# "Configuration"); Hydra checks every override against them, e.g.
# dynamics_model.selection.rule=best or dynamics_model.regressor.population_size=5000.
# Per environment: conf/symbolic_overrides/<overrides>.yaml (these keys) and
# conf/symbolic_overrides/<regressor>/<overrides>.yaml (the regressor's), loaded when they exist.
defaults:
  - /mbrl_symbolic/symbolic_ensemble@dynamics_model
  - /symbolic_regressor: operon
  - _self_
  - optional /symbolic_overrides: ${overrides}

dynamics_model:
  device: ${device}
  seed: ${seed}
  variables:
    env: ${oc.select:overrides.env,null}
    target_is_delta: ${algorithm.target_is_delta}
    learned_rewards: ${algorithm.learned_rewards}
    no_delta_list: ${oc.select:overrides.no_delta_list,null}
    normalized_inputs: ${algorithm.normalize}
    obs_process_fn: ${oc.select:overrides.obs_process_fn,null}
  deprecated_overrides: ${oc.select:overrides,null}

# The ensemble standardises inputs itself and folds that back into its equations, which are
# therefore in the environment's raw variables; the wrapper must not normalise a second time.
algorithm:
  normalize: false
