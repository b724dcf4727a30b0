# @package dynamics_model.regressor
# The paper's Operon settings (its appendix A.1 and B.2), for reproducing it on a bigger machine:
# population 5000, 10000 generations (no evaluation cap), 5 local-search iterations, one objective,
# the paper's CartPole symbols and its 10 threads. Expect hours per training round on 2 cores;
# dynamics_model.budget.fit_time_limit still bounds a round, and warns when it does.
# Per environment: conf/symbolic_overrides/operon_paper/<overrides>.yaml, loaded when it exists.
defaults:
  - _self_
  - optional /symbolic_overrides/operon_paper: ${overrides}

_target_: mbrl_symbolic.regressors.OperonRegressor
allowed_symbols: add,sub,mul,div,sin,cos,pow,constant,variable
objectives: [r2]
population_size: 5000
generations: 10000
row_evaluations: null
max_evaluations: 1000000000000
chunks: 1
retry_r2: 0.0
retry_factor: 1
optimizer_iterations: 5
n_threads: 10
