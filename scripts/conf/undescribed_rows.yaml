# scripts/undescribed_rows.py: what one job (one saved run) measures. The model, its settings and its
# env are the run's own (<measure.run_dir>/.hydra/config.yaml), so this file holds nothing else.
measure:
  out: exp/undescribed_rows
  run_dir: ???  # a stock PETS run folder of the symbolic model (its .hydra/, model file and replay_buffer.npz)

torch_num_threads: 1
root_dir: ./exp
hydra:
  run:
    dir: ${root_dir}/undescribed_rows/${now:%Y.%m.%d}/${now:%H%M%S}
  sweep:
    dir: ${root_dir}/undescribed_rows/${now:%Y.%m.%d}/${now:%H%M%S}
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: undescribed_rows
