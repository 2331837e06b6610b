"""Copy the generated result tables (docs/results/*.md) into README.md verbatim, between the
markers `<!-- NAME.md -->` and `<!-- /NAME.md -->`; `--check` exits 1 if the README differs.

    options-rl readme-tables [--check] [--root DIR]   (DIR: the project's checkout, default .)
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from options_rl.common_io import atomic_write_text
from options_rl.zoo.runs.exits import run_cli


def synced(readme: str, results: Path) -> str:
    """The README text with every marked block replaced by its docs/results file."""

    def block(match: re.Match) -> str:
        name = match.group(1)
        path = results / name
        if not path.is_file():
            raise FileNotFoundError(f"README.md marks {name}, but {path} does not exist")
        return f"<!-- {name} -->\n{path.read_text().rstrip()}\n<!-- /{name} -->"

    return re.sub(r"<!-- ([\w.-]+\.md) -->.*?<!-- /\1 -->", block, readme, flags=re.S)


def main(argv: list[str] | None = None) -> bool:
    parser = argparse.ArgumentParser(prog="options-rl readme-tables", description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="only check that the README is in sync")
    parser.add_argument("--root", type=Path, default=Path("."), help="the project's checkout (default: here)")
    args = parser.parse_args(argv)
    readme = args.root / "README.md"
    if not readme.is_file() or not (args.root / "docs" / "results").is_dir():
        raise ValueError(f"--root {args.root}: no README.md and docs/results/ there (run it in the project's checkout)")
    text = readme.read_text()
    new = synced(text, args.root / "docs" / "results")
    if args.check:
        if new != text:
            print("README.md differs from docs/results: run options-rl readme-tables", file=sys.stderr)
            raise SystemExit(1)
        return True
    if new != text:
        atomic_write_text(readme, new)
        print("README.md updated from docs/results")
    return new != text


if __name__ == "__main__":
    run_cli("options-rl readme-tables", main, sys.argv[1:])
