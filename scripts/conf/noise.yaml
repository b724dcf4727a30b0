# scripts/noise.py: the mbrl-symbolic config (probabilistic symbolic model, CartPole), plus what one grid point measures.
defaults:
  - mbrl_symbolic
  - override overrides: pets_cartpole
  - override dynamics_model: symbolic_gaussian
  - _self_

experiment: noise
device: cpu
# For every model and PETS run: the MLP trained to its best.
overrides:
  num_epochs_train_model: 2000
  patience: 25
  validation_ratio: 0.1
measure:
  out: exp/noise
  part: nll  # nll (calibration of one training round) or pets (stock PETS, first episode)
  sigma: 0.01  # process noise, times each state dimension's clean one-step change (overrides.process_noise)
  size: 200  # part nll: random training transitions
  n_test: 5000  # part nll: held-out noisy transitions
  pets_random: 50  # part pets: random transitions before the one model update
  pets_steps: 200  # part pets: agent steps, one episode of pets_cartpole
  scale_n: 2000  # clean random transitions (seed 999) that give each dimension's one-step change

hydra:
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: noise
