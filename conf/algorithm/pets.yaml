# MBRL-lib's algorithm/pets.yaml, repaired for Hydra 1.3: the agent builds its own optimizer
# from `optimizer_cfg`, so Hydra must not instantiate it recursively.
name: "pets"

agent:
  _target_: mbrl.planning.TrajectoryOptimizerAgent
  _recursive_: false
  action_lb: ???
  action_ub: ???
  planning_horizon: ${overrides.planning_horizon}
  optimizer_cfg: ${action_optimizer}
  replan_freq: 1
  verbose: ${debug_mode}

normalize: true
normalize_double_precision: true
target_is_delta: true
initial_exploration_steps: ${overrides.trial_length}
freq_train_model: ${overrides.freq_train_model}
learned_rewards: ${overrides.learned_rewards}

num_particles: 20
