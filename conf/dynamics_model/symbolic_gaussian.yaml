# @package _global_
# Probabilistic Symbolic-PETS: each output's mean is an expression plus, where it earns its place, a
# learned residual, as in dynamics_model=symbolic; its noise a log-variance fitted on what both leave
# on the member's out-of-bag rows (dynamics_model.noise.model: auto, constant or heteroscedastic).
# The planner samples from these Gaussians, as PETS does. Per environment: as dynamics_model=symbolic.
defaults:
  - /symbolic_model
  - _self_
  - optional /symbolic_overrides: ${overrides}

dynamics_model:
  noise:
    model: auto
