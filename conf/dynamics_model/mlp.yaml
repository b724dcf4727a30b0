# The paper's MLP baseline: a deterministic ensemble of 7 MLPs, 4 hidden layers of 200 SiLU
# units. Adam's learning rate and weight decay (7.5e-4, 3e-5), the batch size (256) and the
# patience (25) are MBRL-lib trainer settings, read from `overrides` (model_lr, model_wd,
# model_batch_size, patience); inputs are normalized by algorithm.normalize (true in pets).
_target_: mbrl.models.GaussianMLP
_recursive_: false
device: ${device}
num_layers: 4
in_size: ???
out_size: ???
ensemble_size: 7
hid_size: 200
deterministic: true
propagation_method: random_model
learn_logvar_bounds: false
activation_fn_cfg:
  _target_: torch.nn.SiLU
