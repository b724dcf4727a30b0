"""Where a training round's fits run: the protocol (:mod:`.base`) and one backend per file."""
from .base import Backend, FitError, FitJob, make_backend
from .processes import ProcessesBackend
from .ray_tasks import RayBackend
from .serial import SerialBackend

BACKENDS = {"serial": SerialBackend, "processes": ProcessesBackend, "ray": RayBackend}

__all__ = ["BACKENDS", "Backend", "FitError", "FitJob", "ProcessesBackend", "RayBackend", "SerialBackend", "make_backend"]
