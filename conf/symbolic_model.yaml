# @package _global_
# What every symbolic dynamics_model option shares (dynamics_model=symbolic, symbolic_gaussian,
# sindy): mbrl_symbolic.SymbolicEnsemble on its structured config (mbrl_symbolic/settings.py), the
# regressor and residual nodes, and MBRL-lib's facts about the inputs and outputs.
defaults:
  - /mbrl_symbolic/symbolic_ensemble@dynamics_model
  - /symbolic_regressor: operon
  - /symbolic_residual: mlp
  - _self_

dynamics_model:
  device: ${device}
  seed: ${seed}
  variables:
    env: ${oc.select:overrides.env,null}
    target_is_delta: ${algorithm.target_is_delta}
    learned_rewards: ${algorithm.learned_rewards}
    no_delta_list: ${oc.select:overrides.no_delta_list,null}
    obs_process_fn: ${oc.select:overrides.obs_process_fn,null}

# The ensemble standardises inputs itself and folds that back into its equations, which are
# therefore in the environment's raw variables; the wrapper must not normalise a second time.
algorithm:
  normalize: false
