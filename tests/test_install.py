"""The plugin as installed: a non-editable build, its config files, its console script, and the
one clear error a broken stack gets."""
import ast
import os
import re
import shutil
import subprocess
import sys
import sysconfig
from importlib import metadata
from pathlib import Path
from typing import Dict

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

import mbrl_symbolic
from mbrl_symbolic import _compat

REPO = Path(__file__).resolve().parents[1]


def test_tests_run_against_the_installed_wheel():
    site = Path(sysconfig.get_paths()["purelib"]).resolve()
    assert Path(mbrl_symbolic.__file__).resolve().is_relative_to(site)
    installed = {p.relative_to(site / "mbrl_symbolic" / "conf") for p in (site / "mbrl_symbolic" / "conf").rglob("*.yaml")}
    shipped = {p.relative_to(REPO / "conf") for p in (REPO / "conf").rglob("*.yaml")}
    assert shipped and installed == shipped


def test_the_wheel_has_every_module_of_the_tree():
    # setuptools finds the packages itself: a subpackage added to the tree is in the wheel.
    site = Path(sysconfig.get_paths()["purelib"]).resolve()
    tree = {p.relative_to(REPO) for top in ("mbrl_symbolic", "hydra_plugins") for p in (REPO / top).rglob("*.py")
            if "conf" not in p.relative_to(REPO).parts}
    assert {p for p in tree if not (site / p).is_file()} == set()
    assert Path("hydra_plugins/mbrl_symbolic_searchpath/__init__.py") in tree


def test_hydra_plugin_is_discoverable():
    from hydra.core.plugins import Plugins
    from hydra.plugins.search_path_plugin import SearchPathPlugin

    names = [p.__name__ for p in Plugins.instance().discover(SearchPathPlugin)]
    assert "MbrlSymbolicSearchPathPlugin" in names


def test_console_script_help():
    exe = shutil.which("mbrl-symbolic", path=str(Path(sys.executable).parent))
    assert exe is not None
    out = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    # The plugin's groups next to MBRL-lib's, and the default model in the composed config.
    assert re.search(r"^dynamics_model: .*\bgaussian_mlp_ensemble\b.*\bsymbolic\b", out.stdout, re.M)
    assert re.search(r"^symbolic_regressor: operon, operon_paper, sindy$", out.stdout, re.M)
    assert re.search(r"^overrides: .*\bpets_cartpole\b.*\bpets_toy_1d\b", out.stdout, re.M)
    assert "_target_: mbrl_symbolic.SymbolicEnsemble" in out.stdout


@pytest.mark.parametrize("dist, version, code", [
    ("hydra-core", "1.0.3", "from mbrl_symbolic import SymbolicEnsemble"),
    ("omegaconf", "2.0.6", "from mbrl_symbolic import SymbolicEnsemble"),
    ("gymnasium", "0.26.3", "from mbrl_symbolic import SymbolicEnsemble"),
    ("mbrl", "0.1.5", "from mbrl_symbolic import SymbolicEnsemble"),
    ("hydra-core", "1.0.3", "import mbrl_symbolic.cli"),  # the console script, before hydra is imported
])
def test_import_names_the_fix_for_a_broken_stack(tmp_path, dist, version, code):
    # A distribution metadata folder earlier on sys.path is what importlib.metadata reports,
    # exactly as if pip had installed that version.
    meta = tmp_path / f"{dist.replace('-', '_')}-{version}.dist-info"
    meta.mkdir()
    (meta / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode != 0
    assert "IncompatibleStackError" in out.stderr
    assert f"{dist} {version} is installed" in out.stderr
    assert "pip install --no-deps mbrl==0.2.0" in out.stderr


def test_missing_package_is_reported(monkeypatch):
    real = _compat.metadata.version

    def fake(name):
        if name == "mbrl":
            raise _compat.metadata.PackageNotFoundError(name)
        return real(name)

    monkeypatch.setattr(_compat.metadata, "version", fake)
    with pytest.raises(_compat.IncompatibleStackError, match="mbrl is not installed"):
        _compat.check_stack()


# mbrl is installed with `pip install --no-deps mbrl==0.2.0` and deliberately not declared
# (pyproject.toml says why); the import checks in mbrl_symbolic._compat name it instead.
UNDECLARED_BY_DESIGN = {"mbrl"}


def _third_party_imports() -> Dict[str, Dict[str, bool]]:
    """``{top-level module: {source file: imported at module level}}`` for the shipped sources."""
    found: Dict[str, Dict[str, bool]] = {}
    for path in sorted([*(REPO / "mbrl_symbolic").rglob("*.py"), *(REPO / "hydra_plugins").rglob("*.py")]):
        tree = ast.parse(path.read_text(), filename=str(path))
        in_function = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                       for n in ast.walk(f)}
        source = str(path.relative_to(REPO))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for top in {name.split(".")[0] for name in names} - set(sys.stdlib_module_names) - {"mbrl_symbolic"}:
                where = found.setdefault(top, {})
                where[source] = where.get(source, False) or id(node) not in in_function
    return found


def test_every_third_party_import_is_declared():
    # What pip installs for `pip install mbrl-symbolic` is the installed wheel's Requires-Dist:
    # a module imported on import must come from a base requirement; one imported inside a
    # function (an optional backend such as ray) may come from an extra.
    base, extras = set(), set()
    for line in metadata.requires("mbrl-symbolic") or []:
        req = Requirement(line)
        (extras if req.marker is not None and "extra" in str(req.marker) else base).add(canonicalize_name(req.name))
    distributions = metadata.packages_distributions()
    missing = []
    for module, files in _third_party_imports().items():
        dists = {canonicalize_name(d) for d in distributions.get(module, [])}
        assert dists, f"{module} (imported in {sorted(files)}) belongs to no installed distribution"
        if dists & UNDECLARED_BY_DESIGN:
            continue
        at_import = sorted(f for f, top in files.items() if top)
        if at_import and not dists & base:
            missing.append(f"{module} ({'/'.join(sorted(dists))}), imported on import by {at_import}")
        elif not dists & (base | extras):
            missing.append(f"{module} ({'/'.join(sorted(dists))}), imported in {sorted(files)}")
    assert not missing, "not declared in pyproject.toml [project] dependencies: " + "; ".join(missing)
