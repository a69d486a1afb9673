"""The README's results block: the tables `usmforce suite paper` writes (results/paper/table.md: Tables I-III,
Fig. 7, the observations, what the errors are made of), between the README's markers BEGIN and END, verbatim.

`python -m usmforce.tools.readme_results [SUITE_FOLDER]` rewrites the block from a suite's results (default
results/paper/, after `make run`); tests/system/test_readme_results.py runs the suite and compares the block
with its table.md, so that no number the README quotes about results is older than the code (a development
tool: the README belongs to the source checkout)."""
from __future__ import annotations

import sys
from pathlib import Path

from usmforce import paths
from usmforce.errors import UsmforceError

README = (paths.CHECKOUT or Path.cwd()) / "README.md"
BEGIN = "<!-- paper-results:begin (python -m usmforce.tools.readme_results; checked by tests/system/test_readme_results.py) -->"
END = "<!-- paper-results:end -->"


def block(readme: str) -> str:
    """The text between the markers (UsmforceError without both, in that order)."""
    i, j = readme.find(BEGIN), readme.find(END)
    if i < 0 or j < i:
        raise UsmforceError(f"{README}: no results block (the lines {BEGIN!r} ... {END!r})")
    return readme[i + len(BEGIN):j].strip("\n") + "\n"


def with_block(readme: str, tables: str) -> str:
    """The README with its results block replaced by `tables` (a suite's table.md)."""
    block(readme)
    i, j = readme.find(BEGIN) + len(BEGIN), readme.find(END)
    return readme[:i] + "\n" + tables.strip("\n") + "\n" + readme[j:]


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    folder = Path(argv[0]) if argv else paths.results_dir("paper")
    table = folder / "table.md"
    if not table.is_file():
        raise UsmforceError(f"{table}: no such file; run `usmforce suite paper` (make run) first")
    README.write_text(with_block(README.read_text(), table.read_text()))
    print(f"wrote the results block of {README} from {table}")
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except UsmforceError as exc:
        print(f"usmforce.tools.readme_results: error: {exc}", file=sys.stderr)
        raise SystemExit(2)
