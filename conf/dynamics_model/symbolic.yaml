# @package _global_
# Symbolic-PETS: an ensemble of Operon expressions (mbrl_symbolic.SymbolicEnsemble).
# Every key is overridable, e.g. dynamics_model.regressor.population_size=5000; the regressor
# node comes from the symbolic_regressor group (operon by default).
defaults:
  - /symbolic_regressor: operon

dynamics_model:
  _target_: mbrl_symbolic.SymbolicEnsemble
  _recursive_: false
  device: ${device}
  in_size: ???
  out_size: ???
  ensemble_size: 7
  propagation_method: random_model
  seed: ${seed}
  target_is_delta: ${algorithm.target_is_delta}
  learned_rewards: ${algorithm.learned_rewards}
  no_delta_list: ${oc.select:overrides.no_delta_list,null}
  num_elites: ${oc.select:overrides.num_elites,null}
  # Variable names in equations: these, else the environment's documented ones
  # (mbrl_symbolic.variable_names), else obs_0, ..., act_0, ...
  obs_names: ${oc.select:overrides.obs_names,null}
  act_names: ${oc.select:overrides.act_names,null}
  env: ${oc.select:overrides.env,null}
  output_clip_margin: 10.0
  # Wall-clock seconds one training round (all members and outputs) may take; each fit's max_time
  # comes from it (serial: what is left shared among the fits left; parallel: a fixed share). A
  # safety net far above a normal round (about 20 s for CartPole at 200 transitions); null: none.
  fit_time_limit: ${oc.select:overrides.symbolic_fit_time_limit,900}
  # How each member's expression is chosen from the search's Pareto front, on its out-of-bag rows:
  # one_se (the smallest within one standard error of the best held-out error), best, bic or mdl.
  model_selection: ${oc.select:overrides.symbolic_model_selection,one_se}
  # With `div` among the symbols: pass over candidates whose divisor has a zero in the data's box
  # widened by this fraction of its width on each side, where CEM samples (null: keep them).
  pole_margin: ${oc.select:overrides.symbolic_pole_margin,0.5}
  # Each search sees at most this many of a member's rows; the chosen law's constants are then
  # fitted on all of them, so a round's cost stops growing with the data (null: all rows).
  search_rows: ${oc.select:overrides.symbolic_search_rows,1000}
  # Before searching, keep last round's law (constants refitted on the new rows) when its
  # held-out error is at most (1 + reuse_tolerance) x what it was (null: search every round).
  reuse_tolerance: ${oc.select:overrides.symbolic_reuse_tolerance,1.0}
  # Where a round's fits run: serial, processes (n_jobs worker processes) or ray (Ray tasks on
  # ray_address, or a local instance of n_jobs CPUs). Each fit uses regressor.n_threads threads.
  fit_backend: ${oc.select:overrides.symbolic_fit_backend,serial}
  n_jobs: ${oc.select:overrides.symbolic_n_jobs,2}
  ray_address: ${oc.select:overrides.symbolic_ray_address,null}
  # What you know: output name -> next-value equation over the variable names, e.g.
  # "+overrides.known_equations={x: 'x + 0.02*x_dot'}"; such outputs are not searched (refit: their
  # constants are fitted). seed_equations: output name -> equations that join the candidates.
  known_equations: ${oc.select:overrides.known_equations,null}
  known_equations_mode: ${oc.select:overrides.known_equations_mode,fixed}
  seed_equations: ${oc.select:overrides.seed_equations,null}
  # >1: after the search, fine-tune each member's constants on open-loop rollouts of this many
  # steps (as the planner uses the model); 1 fits one-step errors only.
  multistep_horizon: ${oc.select:overrides.symbolic_multistep_horizon,1}
  multistep_iterations: ${oc.select:overrides.symbolic_multistep_iterations,50}
  # The planner's no-grad CPU calls as one compiled C function per round (compiled), or traced
  # torch graphs only (torch); compiled falls back to torch where no C compiler is found.
  evaluator: compiled
  # What MBRL-lib's wrapper does to the inputs: the model refuses normalised inputs (it standardises
  # itself) and names processed observations u_0, u_1, ... in its equations.
  normalized_inputs: ${algorithm.normalize}
  obs_process_fn: ${oc.select:overrides.obs_process_fn,null}

  # Deterministic members (dynamics_model=symbolic_gaussian adds a noise model per output).
  noise_model: null
  deterministic: true

# The ensemble standardises inputs itself and folds that back into its equations, which are
# therefore in the environment's raw variables; the wrapper must not normalise a second time.
algorithm:
  normalize: false
