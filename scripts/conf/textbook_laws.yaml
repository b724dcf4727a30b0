# scripts/textbook_laws.py: the mbrl-symbolic config with a textbook system (scripts/_systems.py)
# as the env, plus what one grid point measures.
defaults:
  - mbrl_symbolic
  - override overrides: pets_cartpole
  - _self_

experiment: textbook_laws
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
  out: exp/textbook_laws
  system: pendulum  # a name of scripts/_systems.py SYSTEMS
  steps: 200  # the trajectory's length

hydra:
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: textbook_laws
