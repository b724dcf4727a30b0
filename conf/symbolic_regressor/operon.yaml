# @package dynamics_model.regressor
# Operon (pyoperon's scikit-learn estimator); random_state is set per fit by the ensemble.
_target_: pyoperon.sklearn.SymbolicRegressor
# Per environment in the plugin's overrides (`symbolic_allowed_symbols`).
allowed_symbols: ${oc.select:overrides.symbolic_allowed_symbols,'add,sub,mul,div,constant,variable,sin,cos'}
population_size: 1000
generations: 1000
# The usual stopping rule: bounds one search to a few seconds at a few hundred rows.
max_evaluations: 200000
max_time: 10
optimizer_iterations: 5
objectives: [r2]
max_length: 40
n_threads: 2
