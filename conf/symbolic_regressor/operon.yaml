# @package dynamics_model.regressor
# Operon (mbrl_symbolic.regressors.OperonRegressor: pyoperon's search with a budget that follows the
# rows, early stopping on each member's out-of-bag rows and selection from the Pareto front of
# accuracy and size). random_state is set per fit by the ensemble. Every key can be set per
# environment in an overrides file (`symbolic_<key>`), or directly (dynamics_model.regressor.<key>).
_target_: mbrl_symbolic.regressors.OperonRegressor
# `aq` (a / sqrt(1 + b^2)) instead of `div`: no poles where the planner samples (docs/results.md).
allowed_symbols: ${oc.select:overrides.symbolic_allowed_symbols,'add,sub,mul,aq,constant,variable,sin,cos'}
objectives: ${oc.select:overrides.symbolic_objectives,[r2,length]}
population_size: ${oc.select:overrides.symbolic_population_size,1000}
# The most generations of one fit, all pieces together; pieces are whole generations, so a seed gives
# the same equations with any n_threads.
generations: ${oc.select:overrides.symbolic_generations,1000}
# The budget of one fit in row evaluations: evaluations = row_evaluations / (rows + 140), at most
# max_evaluations, searched in `chunks` pieces and stopped after `patience` pieces without held-out
# improvement; a fit whose held-out R2 stays below retry_r2 runs its budget and then goes on while it
# improves, up to retry_factor x the budget.
row_evaluations: ${oc.select:overrides.symbolic_row_evaluations,2e8}
max_evaluations: ${oc.select:overrides.symbolic_max_evaluations,1000000}
chunks: ${oc.select:overrides.symbolic_chunks,8}
patience: ${oc.select:overrides.symbolic_patience,1}
retry_r2: ${oc.select:overrides.symbolic_retry_r2,0.999}
retry_factor: ${oc.select:overrides.symbolic_retry_factor,4}
max_time: ${oc.select:overrides.symbolic_max_time,60}
optimizer_iterations: ${oc.select:overrides.symbolic_optimizer_iterations,5}
max_length: ${oc.select:overrides.symbolic_max_length,40}
n_threads: 2
