# @package hydra.launcher
# Hydra's submitit launcher for Slurm clusters (pip install "mbrl-symbolic[slurm]"):
#   mbrl-symbolic -m hydra/launcher=slurm hydra.launcher.partition=<yours> dynamics_model=symbolic,mlp seed=0,1,2
# One job per sweep point; Operon and torch threads should match cpus_per_task
# (dynamics_model.regressor.n_threads, torch_num_threads).
defaults:
  - submitit_slurm
  - _self_

timeout_min: 240
nodes: 1
tasks_per_node: 1
cpus_per_task: 4
gpus_per_node: 0
mem_gb: 16
partition: null
array_parallelism: 64
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
