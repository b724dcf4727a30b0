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
  # One model update from the 500 random transitions, then one 10-step episode; PETS refits before
  # every episode (freq_train_model), so overrides.num_steps=30 gives the paper's three episodes.
  num_steps: 10
  # The symbolic model's own settings for this MDP: conf/symbolic_overrides/operon/pets_toy_1d.yaml.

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
