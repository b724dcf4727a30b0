# scripts/residual_learners.py: the model-error protocol (scripts/model_error.py) on one fit of the
# laws, with each residual learner trained on the same rows.
defaults:
  - mbrl_symbolic
  - override overrides: pets_inv_pendulum
  - _self_

experiment: residual_learners
device: cpu
measure:
  out: exp/residual_learners
  size: 1000  # random-policy training transitions
  eval_size: 5000  # random-policy evaluation transitions (seed eval_seed)
  eval_seed: 12345
  learners: [mlp, trees]

hydra:
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: residual_learners
