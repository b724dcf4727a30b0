"""The user pages as a reader finds them: each benchmark page's generated tables are the scripts'
summaries in docs/results/ (`scripts/pages.py --check`), their links lead to files that exist, and
the README, the guide and the benchmark pages name no issue numbers or commit hashes (the history
lives in docs/notes/ and CHANGELOG.md). No fits: a few seconds."""
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES_SCRIPT = ROOT / "scripts" / "pages.py"
BENCHMARKS = ["classic_control", "mujoco", "textbook_odes", "uncertainty", "planning_cost"]
USER_PAGES = [ROOT / "README.md", ROOT / "docs" / "guide.md",
              *(ROOT / "docs" / "benchmarks" / f"{name}.md" for name in BENCHMARKS)]

ISSUE = re.compile(r"\bissues?\s+#?\d+|(?<![\w&/(])#\d+\b", re.I)
# 7-40 hex digits with at least one letter a-f and one digit, not part of a number such as 4.0571e-6
HASH = re.compile(r"(?<![.\w])(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}(?![-+]\d)\b")
LINK = re.compile(r"\]\(([^)\s#]+)(?:#[^)\s]*)?\)")


def _pages(*args, docs=None):
    cmd = [sys.executable, str(PAGES_SCRIPT), *args] + (["--docs", str(docs)] if docs else [])
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


def test_every_benchmark_pages_tables_are_the_scripts_summaries():
    assert sorted(p.stem for p in (ROOT / "docs" / "benchmarks").glob("*.md")) == sorted(BENCHMARKS)
    out = _pages("--check")
    assert out.returncode == 0, out.stderr
    for name in BENCHMARKS:
        assert "<!-- table: results/" in (ROOT / "docs" / "benchmarks" / f"{name}.md").read_text(), name


def test_pages_names_a_stale_page_and_rewrites_it(tmp_path):
    docs = tmp_path / "docs"
    shutil.copytree(ROOT / "docs" / "benchmarks", docs / "benchmarks")
    shutil.copytree(ROOT / "docs" / "results", docs / "results")
    summary = docs / "results" / "noise_pets_summary.md"
    new_row = "| symbolic | 0.5 | 50 | 123 [45, 678] (n=3) |"  # a row no measurement wrote
    summary.write_text(summary.read_text() + new_row + "\n")
    out = _pages("--check", docs=docs)
    assert out.returncode == 1 and "uncertainty.md is stale" in out.stderr, out.stderr
    assert new_row not in (docs / "benchmarks" / "uncertainty.md").read_text()  # --check changes nothing
    assert _pages(docs=docs).returncode == 0
    assert new_row in (docs / "benchmarks" / "uncertainty.md").read_text()
    assert _pages("--check", docs=docs).returncode == 0
    summary.unlink()
    out = _pages("--check", docs=docs)
    assert out.returncode == 1 and "results/noise_pets_summary.md is not a file" in out.stderr, out.stderr


@pytest.mark.parametrize("page", USER_PAGES, ids=lambda p: p.name)
def test_the_user_pages_name_no_issue_numbers_or_commit_hashes(page):
    found = [(n, m.group(0)) for n, line in enumerate(page.read_text().splitlines(), 1)
             for m in [*ISSUE.finditer(line), *HASH.finditer(line)]]
    assert not found, f"{page.relative_to(ROOT)}: {found} (history goes to docs/notes/ or CHANGELOG.md)"


def test_the_checks_catch_what_they_are_for_and_pass_numbers():
    assert ISSUE.search("as issue 21 asked") and ISSUE.search("see #44") and HASH.search("commit 0cd7842,")
    assert HASH.search("(b7047ba)") and HASH.search("3afd7fa's code")
    for text in ("4.05716510266342e-6*x0", "1.1e+00", "2.5e-7-9.8e-6", "20,000 rows", "[#installing](#installing)",
                 "deadbeef", "1234567", "&#123;", "## 1. Model error"):
        assert not ISSUE.search(text) and not HASH.search(text), text


@pytest.mark.parametrize("page", [*USER_PAGES, ROOT / "docs" / "stack.md"], ids=lambda p: p.name)
def test_the_user_pages_links_lead_to_files(page):
    broken = [target for target in LINK.findall(page.read_text())
              if "://" not in target and not (page.parent / target).exists()]
    assert not broken, f"{page.relative_to(ROOT)} links to missing files: {broken}"
