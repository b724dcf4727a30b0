"""The benchmark pages' tables, filled from the scripts' summaries.

A page of docs/benchmarks/ marks each table that a script writes:

    <!-- table: results/model_error_summary.md -->
    ...
    <!-- end table -->

and this script replaces what lies between the two lines with that file (a path under docs/). The
experiment scripts write their `*_summary.md` into their `measure.out`; copy a new one into
docs/results/, then rewrite the pages, or check that they are current (exit status 1, naming each
stale page and missing file):

    .venv/bin/python scripts/pages.py
    .venv/bin/python scripts/pages.py --check
"""
import argparse
import pathlib
import re
import sys
from typing import List

DOCS = pathlib.Path(__file__).resolve().parents[1] / "docs"
BLOCK = re.compile(r"^(<!-- table: (?P<file>\S+) -->\n)(?P<body>.*?)^(<!-- end table -->)$", re.M | re.S)


def filled(page: pathlib.Path, docs: pathlib.Path) -> str:
    """The page with every table block holding its file's text (raises FileNotFoundError naming the file)."""

    def table(block: re.Match) -> str:
        source = docs / block["file"]
        if not source.is_file():
            raise FileNotFoundError(f"{page}: {block['file']} is not a file under {docs}")
        text = source.read_text()
        return block.group(1) + text + ("" if text.endswith("\n") else "\n") + block.group(4)

    return BLOCK.sub(table, page.read_text())


def main(argv: List[str] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if a page is stale")
    parser.add_argument("--docs", type=pathlib.Path, default=DOCS, help="the docs folder (default: this repo's)")
    args = parser.parse_args(argv)
    stale, missing = [], []
    for page in sorted((args.docs / "benchmarks").glob("*.md")):
        try:
            text = filled(page, args.docs)
        except FileNotFoundError as error:
            missing.append(str(error))
            continue
        if text != page.read_text():
            stale.append(page)
            if not args.check:
                page.write_text(text)
                print(f"rewrote {page}")
    for line in missing:
        print(line, file=sys.stderr)
    if args.check:
        for page in stale:
            print(f"{page} is stale: run `.venv/bin/python scripts/pages.py`", file=sys.stderr)
    return 1 if missing or (args.check and stale) else 0

if __name__ == "__main__":
    sys.exit(main())
