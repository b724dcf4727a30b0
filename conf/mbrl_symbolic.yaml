# Primary config of the `mbrl-symbolic` CLI: MBRL-lib's examples/main.yaml, with the plugin's
# defaults (Symbolic-PETS on toy_1d), a device that falls back to the CPU, and explicit threads.
defaults:
  - algorithm: pets
  - dynamics_model: symbolic
  - overrides: pets_toy_1d
  - action_optimizer: cem
  - _self_

seed: 0
device: ${mbrl_symbolic_default_device:}
# torch intra-op threads; on 2-core machines 1 thread is several times faster for planning batches.
torch_num_threads: 1
log_frequency_agent: 1000
save_video: false
debug_mode: false

experiment: default

root_dir: "./exp"
hydra:
  job:
    # As upstream: pets.train writes into the working directory, which is the run folder.
    chdir: true
  run:
    dir: ${root_dir}/${algorithm.name}/${experiment}/${overrides.env}/${now:%Y.%m.%d}/${now:%H%M%S}
  sweep:
    dir: ${root_dir}/${algorithm.name}/${experiment}/${overrides.env}/${now:%Y.%m.%d}/${now:%H%M%S}
