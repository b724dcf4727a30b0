"""Checks, at import time, that the stack MBRL-lib 0.2.0 really runs on is installed."""
from importlib import metadata
from typing import List, Optional, Tuple

from packaging.version import Version

# (distribution, lowest working version, first version known to break), checked in this order.
SUPPORTED: List[Tuple[str, str, Optional[str]]] = [
    ("mbrl", "0.2.0", "0.3"),
    ("hydra-core", "1.3.2", "1.4"),
    ("omegaconf", "2.3.0", "2.4"),
    ("gymnasium", "0.29.0", "0.30"),
]

FIX = (
    "Install the supported stack next to mbrl-symbolic with\n"
    "    pip install --no-deps mbrl==0.2.0\n"
    "    pip install 'hydra-core>=1.3.2,<1.4' 'omegaconf>=2.3,<2.4' 'gymnasium==0.29.1'\n"
    "(mbrl's own pins, hydra-core==1.0.3 and omegaconf<2.1, do not work on Python 3.11), "
    "or run `make setup` in a clone of mbrl-symbolic."
)


class IncompatibleStackError(ImportError):
    """Raised when mbrl, hydra-core, omegaconf or gymnasium is missing or of a broken version."""


def check_stack() -> None:
    """Raises one :class:`IncompatibleStackError` listing every missing or unsupported package."""
    problems = []
    for dist, low, high in SUPPORTED:
        try:
            found = Version(metadata.version(dist))
        except metadata.PackageNotFoundError:
            problems.append(f"{dist} is not installed")
            continue
        if found < Version(low) or (high is not None and found >= Version(high)):
            wanted = f">={low},<{high}" if high else f">={low}"
            problems.append(f"{dist} {found} is installed, mbrl-symbolic needs {dist}{wanted}")
    if problems:
        raise IncompatibleStackError(
            "mbrl-symbolic cannot run on this environment: "
            + "; ".join(problems)
            + ".\n"
            + FIX
        )


def allow_mbrl_checkpoints() -> None:
    """Lets ``torch.load`` read the model files MBRL-lib 0.2.0 writes, under torch >= 2.6.

    ``GaussianMLP.save`` stores its elite indices as numpy integers (``ModelTrainer`` sets them
    from ``np.argsort``), and torch's ``weights_only`` default refuses numpy scalars, so
    ``GaussianMLP.load`` (and ``create_one_dim_tr_model(..., model_dir=...)``) fails on MBRL-lib's own
    files. This adds to torch's allowlist only the numpy reconstructors of integer scalars: data, not code.
    """
    import numpy as np
    import torch

    if not hasattr(torch.serialization, "add_safe_globals"):  # torch < 2.4, whose torch.load reads them anyway
        return
    integer_dtypes = [type(np.dtype(t)) for t in (np.int8, np.int16, np.int32, np.int64,
                                                    np.uint8, np.uint16, np.uint32, np.uint64)]
    torch.serialization.add_safe_globals([np._core.multiarray.scalar, np.dtype, *integer_dtypes])
