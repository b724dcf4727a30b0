# MBRL-lib's dynamics_model/basic_ensemble.yaml, repaired for Hydra 1.3: BasicEnsemble
# instantiates its members from `member_cfg` itself, and each member its activation.
_target_: mbrl.models.BasicEnsemble
_recursive_: false
ensemble_size: 5
device: ${device}
propagation_method: fixed_model
member_cfg:
  _target_: mbrl.models.GaussianMLP
  _recursive_: false
  device: ${device}
  num_layers: 4
  in_size: ???
  out_size: ???
  hid_size: 200
  deterministic: false
  activation_fn_cfg:
    _target_: torch.nn.SiLU
