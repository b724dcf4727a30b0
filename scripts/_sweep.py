"""Experiments as Hydra apps: each script measures one point of its grid, and a Hydra multirun
(with the plugin's launchers: ``hydra/launcher=local``, ``slurm``, ``ray_local``) sweeps the grid.

A script's config (``scripts/conf/<script>.yaml``) is the ``mbrl-symbolic`` config plus its
``measure`` node (a probe of a saved run holds only the ``measure`` node: the run's config gives the
rest), so a grid point is written with the overrides a user already knows::

    .venv/bin/python scripts/model_error.py -m dynamics_model=symbolic,mlp measure.size=20,200 \\
        seed=0,1,2 hydra/launcher=local

Each job writes its rows to ``<measure.out>/rows/<its overrides>.<hash>.json`` and skips the job when
that file exists, so a sweep resumes where it stopped. When a run or multirun ends, the
:class:`Summary` callback rewrites the script's summary (its ``summarise(rows, out)``) from every
row under ``measure.out``; ``scripts/aggregate.py measure.script=<script> measure.folders=[<out>,...]``
does the same by hand. Scripts that are not one grid point per job (``bench.py``, ``aggregate.py``)
run through :func:`app` alone.
"""
import hashlib
import importlib
import json
import logging
import pathlib
import re
from typing import Any, Callable, Dict, List, Sequence, Union

import hydra
import omegaconf
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback

from mbrl_symbolic.atomic import atomic_write
from mbrl_symbolic.config import register_resolvers

log = logging.getLogger(__name__)
Rows = Union[Dict[str, Any], List[Dict[str, Any]]]
CONF = str(pathlib.Path(__file__).parent / "conf")


def out_dir(cfg: omegaconf.DictConfig) -> pathlib.Path:
    """``measure.out`` from the folder the script was started in (jobs run in their run folders)."""
    return pathlib.Path(hydra.utils.to_absolute_path(cfg.measure.out))


def choice(group: str) -> str:
    """The job's option of a config group, as the sweep names it (``dynamics_model`` -> ``mlp``)."""
    return HydraConfig.get().runtime.choices[group]


def write_atomically(path: pathlib.Path, text: str) -> None:
    """``path`` written whole or not at all (:func:`mbrl_symbolic.atomic.atomic_write`), its folder
    made first, so that two jobs writing it at once, or a job that dies, never leave half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, text)


def read_rows(out: pathlib.Path) -> List[Dict[str, Any]]:
    """Every row measured into ``out``, in the order of their files' names."""
    rows = []
    for path in sorted((out / "rows").glob("*.json")):
        rows.extend(json.loads(path.read_text()))
    return rows


def app(script: str, job: Callable[[omegaconf.DictConfig], None]) -> None:
    """Runs ``job`` as the Hydra app of ``scripts/conf/<script>.yaml``, with torch's threads set."""
    register_resolvers()

    @hydra.main(version_base="1.1", config_path=CONF, config_name=script)
    def run(cfg: omegaconf.DictConfig) -> None:
        torch.set_num_threads(cfg.torch_num_threads)
        job(cfg)

    run()


def main(script: str, measure: Callable[[omegaconf.DictConfig], Rows]) -> None:
    """Runs ``measure`` as the Hydra app of ``scripts/conf/<script>.yaml``: one grid point per job."""

    def job(cfg: omegaconf.DictConfig) -> None:
        name = HydraConfig.get().job.override_dirname or "defaults"
        readable = re.sub(r"[^\w.,=+-]", "_", name)[:100]
        path = out_dir(cfg) / "rows" / f"{readable}.{hashlib.sha1(name.encode()).hexdigest()[:10]}.json"
        if path.exists():
            log.info("%s is measured already (%s)", name, path)
            return
        rows = measure(cfg)
        rows = [rows] if isinstance(rows, dict) else list(rows)
        write_atomically(path, json.dumps(rows, indent=1))  # a job that dies leaves no half row file
        for row in rows:
            print(row, flush=True)

    app(script, job)


class Summary(Callback):
    """Rewrites ``<script>.summarise(rows, out)`` from all rows when a run or a multirun ends.

    Args:
        script (str): the script's module name in ``scripts/`` (e.g. ``poles``).
    """

    def __init__(self, script: str):
        self.script = script

    def on_run_end(self, config: omegaconf.DictConfig, **kwargs: Any) -> None:
        self.summarise(out_dir(config))

    def on_multirun_end(self, config: omegaconf.DictConfig, **kwargs: Any) -> None:
        self.summarise(out_dir(config))

    def summarise(self, out: pathlib.Path) -> None:
        rows = read_rows(out)
        if rows:
            importlib.import_module(self.script).summarise(rows, out)


def cells(rows: Sequence[Dict[str, Any]], **match: Any) -> List[Dict[str, Any]]:
    """The rows whose fields equal ``match``."""
    return [r for r in rows if all(r.get(k) == v for k, v in match.items())]
