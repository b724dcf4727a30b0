# @package _global_
# Gymnasium's Pendulum-v1 swing-up with a learned reward (MBRL-lib ships no PETS overrides for it):
# 200 random transitions (one episode, hanging), then PETS refits after every 200-step episode.
# The CEM settings are pets_cartpole's, with a 30-step horizon: a swing-up takes 2-3 s (40-60 steps).
overrides:
  env: gym___Pendulum-v1
  term_fn: no_termination
  learned_rewards: true
  trial_length: 200
  num_steps: 1000

  num_elites: 5
  model_lr: 7.5e-4
  model_wd: 3e-5
  model_batch_size: 256
  validation_ratio: 0.1
  freq_train_model: 200
  patience: 25
  num_epochs_train_model: 2000

  planning_horizon: 30
  cem_num_iters: 5
  cem_elite_ratio: 0.1
  cem_population_size: 350
  cem_alpha: 0.1
  cem_clipped_normal: false

algorithm:
  initial_exploration_steps: 200
  dataset_size: 10000
