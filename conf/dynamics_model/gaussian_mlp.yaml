# MBRL-lib's dynamics_model/gaussian_mlp.yaml, repaired for Hydra 1.3 (see gaussian_mlp_ensemble).
_target_: mbrl.models.GaussianMLP
_recursive_: false
device: ${device}
num_layers: 4
in_size: ???
out_size: ???
ensemble_size: 1
hid_size: 200
deterministic: false
activation_fn_cfg:
  _target_: torch.nn.SiLU
