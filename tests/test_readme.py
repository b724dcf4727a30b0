"""The README as a user reads it: its Python example runs as written, the settings it names exist, and
it stays short (under 250 lines, no table cell over 40 words)."""
import re
from pathlib import Path

import omegaconf

from mbrl_symbolic import settings

ROOT = Path(__file__).parents[1]
README = (ROOT / "README.md").read_text()


def _section(title: str) -> str:
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", README, re.M | re.S)
    assert match, f"README.md has no section {title!r}"
    return match.group(1)


def test_the_python_quick_start_runs_as_written(capsys):
    code = re.search(r"```python\n(.*?)```", _section("Quick start"), re.S).group(1)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)  # a real Operon fit
    model, x = namespace["model"], namespace["x"]
    assert model.predict(x).shape == (3, len(x), 1)
    printed = capsys.readouterr().out.splitlines()
    assert printed[-2].startswith("[Eq(v'") and printed[-1] == f"(3, {len(x)}, 1)"


def test_the_settings_the_readme_names_exist():
    regressor = omegaconf.OmegaConf.load(ROOT / "mbrl_symbolic" / "conf" / "symbolic_regressor" / "operon.yaml")
    known = {f"{group}.{f.name}" for group, cls in settings.GROUPS.items() for f in settings.fields(cls)}
    known |= {f"regressor.{key}" for key in regressor if key != "defaults"}
    residual = omegaconf.OmegaConf.load(ROOT / "mbrl_symbolic" / "conf" / "symbolic_residual" / "mlp.yaml")
    known |= {"residual"} | {f"residual.{key}" for key in residual if key != "_target_"}
    named = re.findall(r"^\| `([a-z_.]+)` \|", _section("Settings users change most"), re.M)
    assert len(named) == 8 and set(named) <= known, set(named) - known


def test_the_readme_stays_short():
    assert len(README.splitlines()) < 250
    cells = [cell for line in README.splitlines() if line.startswith("|") for cell in line.strip("|").split("|")]
    assert cells and max(len(cell.split()) for cell in cells) <= 40
