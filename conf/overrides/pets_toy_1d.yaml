# @package _global_
# The paper's toy 1-D MDP (its Eq. 3 and appendix B.1): learned reward, 10-step episodes.
overrides:
  env: toy_1d
  env_cfg:
    _target_: mbrl_symbolic.envs.Toy1DEnv
    max_episode_steps: ${overrides.trial_length}
  term_fn: no_termination
  learned_rewards: true
  trial_length: 10
  # One model update from the 500 random transitions, then one 10-step episode: with the budgets
  # below each update is 14 Operon searches (about 3 minutes on 2 cores), and PETS refits before
  # every episode (freq_train_model), so overrides.num_steps=30 gives the paper's three episodes
  # in about three times as long.
  num_steps: 10
  obs_names: [s]
  act_names: [a]
  symbolic_allowed_symbols: add,sub,mul,div,constant,variable,sin,exp,abs
  # The reward law cos(2 pi s') exp(|s'| / 3) is the hard output of this MDP. Measured with
  # scripts/toy_reward_budget.py (500 random transitions, docs/results.md): population 1000 with
  # 2e5 evaluations never found it; 1e6 evaluations and room for long expressions (max_length 50)
  # found it in about half of the searches, in about 20 s each on 2 cores.
  symbolic_population_size: 1000
  symbolic_max_evaluations: 1000000
  symbolic_max_length: 50
  symbolic_optimizer_iterations: 5
  symbolic_max_time: 60

  num_elites: 3
  model_lr: 7.5e-4
  model_wd: 3e-5
  model_batch_size: 256
  validation_ratio: 0.1
  freq_train_model: 10
  patience: 25
  num_epochs_train_model: 2000

  planning_horizon: 3
  cem_num_iters: 10
  cem_elite_ratio: 0.1
  cem_population_size: 1000
  cem_alpha: 0.1
  cem_clipped_normal: true

algorithm:
  # MBRL-lib's deterministic MLP ensemble needs population x particles to be a multiple of the
  # elites (3): the stock 20 particles x 1000 would stop MLP-PETS with an error.
  num_particles: 21
  # Random transitions collected before the first model update.
  initial_exploration_steps: 500
  # MBRL-lib sizes the replay buffer to overrides.num_steps otherwise, which would drop most of
  # the random transitions.
  dataset_size: 10000
