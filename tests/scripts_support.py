"""What the script tests share: tiny budgets and a runner for the scripts in scripts/."""
import csv
import json
import os
import subprocess
from pathlib import Path
from typing import Dict, List

from fit_seed_shift import python_command

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
# For runs of the symbolic model only.
TINY_SYMBOLIC = ["dynamics_model.regressor.population_size=60", "++dynamics_model.regressor.max_evaluations=3000",
                 "++dynamics_model.regressor.generations=30", "overrides.num_epochs_train_model=3"]
# For sweeps over the symbolic model and others: top-level keys that only the Operon regressor reads
# (conf/symbolic_regressor/operon.yaml).
TINY = ["++symbolic_search.population_size=60", "++symbolic_search.row_evaluations=5e5",
        "overrides.num_epochs_train_model=3"]
TINY_CEM = ["overrides.cem_population_size=40", "overrides.cem_num_iters=2", "algorithm.num_particles=6"]  # 240 rows: a multiple of 3 and 5 elites


def run_script(name: str, args: List[str], cwd: Path) -> subprocess.CompletedProcess:
    """``scripts/<name>`` with ``args`` in a fresh process, as a user runs it; it must succeed."""
    out = subprocess.run(python_command(str(SCRIPTS / name), *args), cwd=cwd, capture_output=True, text=True,
                         timeout=300, env=dict(os.environ, HYDRA_FULL_ERROR="1"))
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    return out


def rows(path: Path) -> List[Dict[str, str]]:
    """The rows of a CSV file."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def sweep_rows(out: Path) -> List[Dict]:
    """The rows a Hydra-run script measured into ``out`` (scripts/_sweep.py), one file per job."""
    return [row for path in sorted((out / "rows").glob("*.json")) for row in json.loads(path.read_text())]
