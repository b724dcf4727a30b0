# @package dynamics_model.regressor
# pysindy's STLSQ over polynomial (degree 2) and Fourier (1 frequency) features.
_target_: mbrl_symbolic.regressors.SINDyRegressor
degree: 2
n_frequencies: 1
threshold: 0.02
alpha: 0.05
max_iter: 20
