# scripts/poles.py: the mbrl-symbolic config (symbolic model, CartPole), plus what one grid point measures.
defaults:
  - mbrl_symbolic
  - override overrides: pets_cartpole
  - _self_

experiment: poles
device: cpu
measure:
  out: exp/poles
  variant: aq  # aq, div+rejection or div (scripts/poles.py VARIANTS)
  n: 200  # random training transitions
  n_test: 2000
  box_points: 20000

hydra:
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: poles
