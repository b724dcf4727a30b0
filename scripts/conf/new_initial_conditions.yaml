# scripts/new_initial_conditions.py: the mbrl-symbolic config with a textbook system (scripts/_systems.py)
# as the env, plus what one grid point measures.
defaults:
  - mbrl_symbolic
  - override overrides: pets_cartpole
  - _self_

experiment: new_initial_conditions
device: cpu
overrides:
  env: textbook_${measure.system}
  env_cfg:
    _target_: _systems.ODEEnv
    system: ${measure.system}
    max_episode_steps: ${overrides.trial_length}
  term_fn: no_termination
  learned_rewards: false
  trial_length: ${measure.steps}
measure:
  out: exp/new_initial_conditions
  system: pendulum  # a name of scripts/_systems.py SYSTEMS (`python scripts/_systems.py` lists them all)
  steps: 200  # the one training trajectory's length, and each scored rollout's
  holds: 0.9  # an open-loop rollout "holds" when its R^2 (mean over state dimensions) is at least this

hydra:
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: new_initial_conditions
