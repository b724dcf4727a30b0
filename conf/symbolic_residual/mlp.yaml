# @package dynamics_model.residual
# Residual members (mbrl_symbolic.residuals.MLPLearner; each key is documented once, in its
# docstring): a small network per member on what its laws leave, kept per output where held-out
# rows show it helps, fading beyond the member's data. `symbolic_residual=none`: laws alone.
_target_: mbrl_symbolic.residuals.MLPLearner
hid_sizes: [16, 64]
num_layers: 2
max_steps: 20000
penalty: 0.01
batch_size: 256
lr: 0.003
min_gain: 0.1
min_r2_gain: 0.001
band_margin: 1.0
