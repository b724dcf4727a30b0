# @package dynamics_model.regressor
# pysindy's STLSQ over polynomial (degree 2) and Fourier (1 frequency) features.
# Per environment: conf/symbolic_overrides/sindy/<overrides>.yaml, loaded when it exists.
defaults:
  - _self_
  - optional /symbolic_overrides/sindy: ${overrides}

_target_: mbrl_symbolic.regressors.SINDyRegressor
degree: 2
n_frequencies: 1
threshold: 0.02
alpha: 0.05
max_iter: 20
