# MBRL-lib's dynamics_model/gaussian_mlp_ensemble.yaml, repaired for Hydra 1.3: GaussianMLP
# instantiates `activation_fn_cfg` itself.
_target_: mbrl.models.GaussianMLP
_recursive_: false
device: ${device}
num_layers: 4
in_size: ???
out_size: ???
ensemble_size: 7
hid_size: 200
deterministic: false
propagation_method: random_model
learn_logvar_bounds: false
activation_fn_cfg:
  _target_: torch.nn.SiLU
