# scripts/model_error.py: the mbrl-symbolic config (symbolic model, CartPole), plus what one grid point measures.
defaults:
  - mbrl_symbolic
  - override overrides: pets_cartpole
  - _self_

experiment: model_error
device: cpu
overrides:
  # The paper's MLP training (up to 2000 epochs, patience 25, held-out elite selection), for every
  # model and environment; the symbolic model fits once per round whatever the epochs say.
  num_epochs_train_model: 2000
  patience: 25
  validation_ratio: 0.1
measure:
  out: exp/model_error
  size: 10  # random-policy training transitions
  eval_size: 50000  # the fixed evaluation set (random policy), collected once per environment into `out`
  eval_seed: 12345
  label: null  # written in the model column instead of the dynamics_model name (e.g. mlp_val0)

hydra:
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: model_error
