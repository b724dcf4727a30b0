# @package hydra.launcher
# Hydra's joblib launcher sized for a 2-core machine: `mbrl-symbolic -m ... hydra/launcher=local`.
# Two jobs at a time; each job's torch uses torch_num_threads (1 by default) and each Operon search
# n_threads threads (2), so two symbolic jobs share the cores; in a symbolic-only sweep add
# dynamics_model.regressor.n_threads=1.
defaults:
  - joblib
  - _self_

n_jobs: 2
