# scripts/learning_curve.py: the mbrl-symbolic config (symbolic model, CartPole), plus what one grid point measures.
defaults:
  - mbrl_symbolic
  - override overrides: pets_cartpole
  - _self_

experiment: learning_curve
device: cpu
overrides:
  # The paper's MLP training (up to 2000 epochs, patience 25); the symbolic model fits once per round.
  num_epochs_train_model: 2000
  patience: 25
measure:
  out: exp/learning_curve
  initial_random: 10  # random transitions before the first update (>= 1)
  eval_every: 10  # agent transitions between evaluations (>= 1)
  max_transitions: 20  # collected transitions in total (>= initial_random)
  eval_episodes: 3

hydra:
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: learning_curve
