# scripts/toy_mdp.py: the mbrl-symbolic config (symbolic model, the toy 1-D MDP), plus what one grid point measures.
defaults:
  - mbrl_symbolic
  - override overrides: pets_toy_1d
  - _self_

experiment: toy_mdp
device: cpu
measure:
  out: exp/toy_mdp
  size: 500  # random-policy transitions before the one model update (the paper's 500 and 20)
  eval_episodes: 3
  grid_step: 1.0e-3  # the dynamic-programming grid step of the exact optimum

hydra:
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: toy_mdp
