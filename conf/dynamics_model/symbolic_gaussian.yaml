# @package _global_
# Probabilistic Symbolic-PETS: each output's mean is an expression, as in dynamics_model=symbolic,
# and its noise a log-variance fitted on the residuals of the member's out-of-bag rows
# (dynamics_model.noise.model: auto, constant or heteroscedastic). The planner samples from these
# Gaussians, as PETS does.
defaults:
  - symbolic
  - _self_

dynamics_model:
  noise:
    model: auto
