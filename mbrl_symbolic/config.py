"""OmegaConf resolvers used by the plugin's configs."""
import torch
from omegaconf import OmegaConf


def default_device() -> str:
    return "cuda:0" if torch.cuda.is_available() else "cpu"


def register_resolvers() -> None:
    """``${mbrl_symbolic_default_device:}``: CUDA when available, else the CPU."""
    if not OmegaConf.has_resolver("mbrl_symbolic_default_device"):
        OmegaConf.register_new_resolver("mbrl_symbolic_default_device", default_device)
