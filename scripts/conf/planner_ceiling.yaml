# scripts/planner_ceiling.py: the mbrl-symbolic config (its env and planner settings; InvertedPendulum),
# plus what one job (one seed) measures. No model is learned: the planner plans on the simulator.
defaults:
  - mbrl_symbolic
  - override overrides: pets_inv_pendulum
  - _self_

experiment: planner_ceiling
device: cpu
measure:
  out: exp/planner_ceiling
  episodes: 3  # episodes per seed, from env.reset(seed=seed + episode)
  max_steps: null  # cut each episode after this many steps; null: as the env ends it

hydra:
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: planner_ceiling
