# scripts/step_response.py: what one job (one saved run) measures. The model, its settings and its env
# are the run's own (<measure.run_dir>/.hydra/config.yaml), so this file holds nothing else.
measure:
  out: exp/step_response
  run_dir: ???  # a stock PETS run folder (its .hydra/, model file and replay_buffer.npz), symbolic or MLP
  steps: null  # steps per rollout; null: the run's planning horizon
  seed: 0  # seeds the env's reset state, the rollouts' start

torch_num_threads: 1
root_dir: ./exp
hydra:
  run:
    dir: ${root_dir}/step_response/${now:%Y.%m.%d}/${now:%H%M%S}
  sweep:
    dir: ${root_dir}/step_response/${now:%Y.%m.%d}/${now:%H%M%S}
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: step_response
