# @package dynamics_model.regressor
# Operon (mbrl_symbolic.regressors.OperonRegressor; each key is documented once, in its docstring):
# a search budget that follows the rows, early stopping on each member's out-of-bag rows and
# selection from the Pareto front of accuracy and size. random_state is set per fit.
# Per environment: conf/symbolic_overrides/operon/<overrides>.yaml, loaded when it exists.
defaults:
  - _self_
  - optional /symbolic_overrides/operon: ${overrides}

_target_: mbrl_symbolic.regressors.OperonRegressor
# `aq` (a / sqrt(1 + b^2)) instead of `div`: no poles where the planner samples (docs/notes/results_log.md).
allowed_symbols: add,sub,mul,aq,constant,variable,sin,cos
objectives: [r2, length]
# One search's budget, in row evaluations: a count, the same on every machine (how it is spent:
# OperonRegressor's chunks, patience and retries). A run that also trains other models (a sweep
# over dynamics_model) shrinks every symbolic search with top-level keys that those models do not
# read: ++symbolic_search.row_evaluations=5e5 ++symbolic_search.population_size=60
row_evaluations: ${oc.select:symbolic_search.row_evaluations,2e8}
population_size: ${oc.select:symbolic_search.population_size,1000}
optimizer_iterations: 5
max_length: 40
# null: every core for a serial round, one thread per fit where fits run side by side.
n_threads: null
