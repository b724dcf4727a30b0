# scripts/model_selection.py: the mbrl-symbolic config (symbolic model, CartPole), plus what one grid point measures.
defaults:
  - mbrl_symbolic
  - override overrides: pets_cartpole
  - _self_

experiment: model_selection
device: cpu
measure:
  out: exp/model_selection
  size: 200  # random training transitions
  noise: 0.0  # Gaussian noise on the next states, relative to each target's standard deviation
  n_test: 5000  # clean held-out transitions (the same for every job: seed 1000)

hydra:
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: model_selection
