# @package dynamics_model.regressor
# Operon (mbrl_symbolic.regressors.OperonRegressor; each key is documented once, in its docstring):
# a search budget that follows the rows, early stopping on each member's out-of-bag rows and
# selection from the Pareto front of accuracy and size. random_state is set per fit.
# Per environment: conf/symbolic_overrides/operon/<overrides>.yaml, loaded when it exists.
defaults:
  - _self_
  - optional /symbolic_overrides/operon: ${overrides}

_target_: mbrl_symbolic.regressors.OperonRegressor
# `aq` (a / sqrt(1 + b^2)) instead of `div`: no poles where the planner samples (docs/results.md).
allowed_symbols: add,sub,mul,aq,constant,variable,sin,cos
objectives: [r2, length]
# The search's size. A run that also trains other models (a sweep over dynamics_model) shrinks
# every symbolic search with top-level keys that those models do not read, e.g.
# ++symbolic_search.population_size=60 ++symbolic_search.generations=30 ++symbolic_search.max_evaluations=3000
population_size: ${oc.select:symbolic_search.population_size,1000}
generations: ${oc.select:symbolic_search.generations,1000}
# The budget of one search, in row evaluations: the same on every machine (see OperonRegressor).
row_evaluations: 2e8
max_evaluations: ${oc.select:symbolic_search.max_evaluations,1000000}
chunks: 8
patience: 1
retry_r2: 0.999
retry_factor: 4
# A safety net only (whole seconds per search); budget.fit_time_limit bounds a round.
max_time: null
optimizer_iterations: 5
max_length: 40
# null: every core for a serial round, one thread per fit where fits run side by side.
n_threads: null
