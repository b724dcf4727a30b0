# @package hydra.launcher
# Hydra's Ray launcher (pip install "mbrl-symbolic[ray]"): runs sweep points as Ray tasks.
#   mbrl-symbolic -m hydra/launcher=ray_local dynamics_model=symbolic,mlp seed=0,1,2
# address null starts a local Ray instance; for an existing cluster set
# hydra.launcher.ray.init.address=auto (or ray://<head>:10001).
defaults:
  - ray
  - _self_

ray:
  init:
    address: null
  remote:
    # CPUs Ray reserves per sweep point; match dynamics_model.regressor.n_threads.
    num_cpus: 1
