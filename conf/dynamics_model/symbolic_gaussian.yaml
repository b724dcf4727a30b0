# @package _global_
# Probabilistic Symbolic-PETS: each output's mean is an expression, as in dynamics_model=symbolic,
# and its noise a log-variance fitted on the residuals of the member's out-of-bag rows: a constant,
# or an expression of the inputs where that predicts held-out residuals better (noise_model auto;
# also constant, heteroscedastic). The planner samples from these Gaussians, as PETS does.
defaults:
  - symbolic

dynamics_model:
  noise_model: ${oc.select:overrides.symbolic_noise_model,auto}
  deterministic: false
