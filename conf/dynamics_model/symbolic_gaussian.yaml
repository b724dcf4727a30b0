# @package _global_
# Probabilistic Symbolic-PETS: each output's mean is an expression, as in dynamics_model=symbolic,
# and its noise a log-variance fitted on the residuals of the member's out-of-bag rows
# (dynamics_model.noise.model: auto, constant or heteroscedastic). The planner samples from these
# Gaussians, as PETS does. Per environment: as dynamics_model=symbolic.
defaults:
  - /symbolic_model
  - _self_
  - optional /symbolic_overrides: ${overrides}

dynamics_model:
  noise:
    model: auto
  # The noise models are fitted on the laws' residuals, so the means are the laws alone.
  residual: null
