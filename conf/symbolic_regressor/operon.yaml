# @package dynamics_model.regressor
# Operon: pyoperon's scikit-learn estimator, with its result as an Expression (same parameters);
# random_state is set per fit by the ensemble.
# Operators and budgets can be set per environment in an overrides file (`symbolic_<key>`).
_target_: mbrl_symbolic.regressors.OperonRegressor
allowed_symbols: ${oc.select:overrides.symbolic_allowed_symbols,'add,sub,mul,div,constant,variable,sin,cos'}
population_size: ${oc.select:overrides.symbolic_population_size,1000}
generations: ${oc.select:overrides.symbolic_generations,1000}
# The usual stopping rule (Operon counts local-search steps too). On CartPole random-policy data
# 1e5 gave the same held-out NMSE as 2e5 (1e-7 or better) in half the time: docs/bench.md.
max_evaluations: ${oc.select:overrides.symbolic_max_evaluations,100000}
max_time: ${oc.select:overrides.symbolic_max_time,10}
optimizer_iterations: ${oc.select:overrides.symbolic_optimizer_iterations,5}
max_length: ${oc.select:overrides.symbolic_max_length,40}
objectives: [r2]
n_threads: 2
