# scripts/open_loop.py: the mbrl-symbolic config (symbolic model, CartPole), plus what one grid point measures.
defaults:
  - mbrl_symbolic
  - override overrides: pets_cartpole
  - _self_

experiment: open_loop
device: cpu
measure:
  out: exp/open_loop
  n: 50  # random training transitions
  steps: 15  # open-loop steps scored; sweep dynamics_model.multistep.horizon=1,<steps> to fine-tune on them
  n_test: 3000  # held-out random transitions

hydra:
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: open_loop
