# scripts/joint_limit.py: the mbrl-symbolic config of the refits (symbolic model, InvertedPendulum), plus
# what one job (one saved pets_inv_pendulum run) measures. The saved model is the run's own.
defaults:
  - mbrl_symbolic
  - override overrides: pets_inv_pendulum
  - _self_

experiment: joint_limit
device: cpu
measure:
  out: exp/joint_limit
  run_dir: ???  # a stock PETS run folder on pets_inv_pendulum (its .hydra/, model file and replay_buffer.npz)
  # saved: the run's own model; default and default+fmin,fmax: refits on the run's buffer with the shipped
  # operator set and with the hinges added ([]: only list the episode ends)
  symbols: [saved, default, "default+fmin,fmax"]
  n_test: 200  # MuJoCo transitions per band of cart positions

hydra:
  callbacks:
    summary:
      _target_: _sweep.Summary
      script: joint_limit
