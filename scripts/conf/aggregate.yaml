# scripts/aggregate.py: which folders to summarise, and how. It writes next to them (or to `out`), so
# Hydra keeps no run folder and no log file of its own.
defaults:
  - override hydra/job_logging: stdout
  - _self_

measure:
  folders: ???  # a folder or a list of them: Hydra multirun folders of `mbrl-symbolic -m ...` (each holds 0/, 1/, ...)
  threshold: 200.0  # the episode reward that counts as solved
  out: null  # where the tables and the plot go; null: the first folder
  script: null  # an experiment script's name (e.g. model_error): summarise the rows of its measure.out folders instead

torch_num_threads: 1
hydra:
  output_subdir: null
  job:
    chdir: false
  run:
    dir: .
