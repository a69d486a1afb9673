"""The result blocks of the README and docs/results.md: what `usmforce suite paper` writes into
results/paper/table.md (Tables I-III, Fig. 7, the observations, what the errors are made of), verbatim between
each page's markers BEGIN and END. docs/results.md holds the whole file; the README its Table II and the count
line of the observations.

`python -m usmforce.tools.readme_results [SUITE_FOLDER]` rewrites both blocks from a suite's results (default
results/paper/, after `make run`); tests/system/test_readme_results.py runs the suite and compares, so that no
number the pages quote about the paper's experiments is older than the code (a development tool: the pages
belong to the source checkout)."""
from __future__ import annotations

import sys
from pathlib import Path

from usmforce import paths
from usmforce.errors import UsmforceError

ROOT = paths.CHECKOUT or Path.cwd()
README = ROOT / "README.md"
RESULTS_PAGE = ROOT / "docs" / "results.md"
BEGIN = "<!-- paper-results:begin (python -m usmforce.tools.readme_results; checked by tests/system/test_readme_results.py) -->"
END = "<!-- paper-results:end -->"
README_TABLE = "Table II:"                      # the section of table.md the README quotes whole
OBSERVATIONS = "The paper's observations"       # ... and of this one its count line


def sections(table_md: str) -> dict:
    """table.md's sections: heading (without '### ') -> the section's text, heading included."""
    out, title = {}, None
    for line in table_md.splitlines(keepends=True):
        if line.startswith("### "):
            title = line[4:].strip()
            out[title] = ""
        if title is not None:
            out[title] += line
    return out


def _section(found: dict, prefix: str, source: str) -> str:
    hits = [text for title, text in found.items() if title.startswith(prefix)]
    if len(hits) != 1:
        raise UsmforceError(f"{source}: expected one section titled '{prefix}...', found {len(hits)}")
    return hits[0]


def readme_part(table_md: str, source: str = "table.md") -> str:
    """The README's block: the Table II section and the observations' count line (docs/results.md has the rest)."""
    found = sections(table_md)
    table2 = _section(found, README_TABLE, source).rstrip("\n")
    count = next(p for p in _section(found, OBSERVATIONS, source).split("\n\n")[1:] if p.strip())
    return f"{table2}\n\n**The paper's observations:** {count.strip()} (docs/results.md lists them)\n"


def page_parts(table_md: str) -> dict:
    """page -> the text its block holds."""
    return {README: readme_part(table_md), RESULTS_PAGE: table_md.strip("\n") + "\n"}


def block(text: str, page: Path = README) -> str:
    """The text between the markers (UsmforceError without both, in that order)."""
    i, j = text.find(BEGIN), text.find(END)
    if i < 0 or j < i:
        raise UsmforceError(f"{page}: no results block (the lines {BEGIN!r} ... {END!r})")
    return text[i + len(BEGIN):j].strip("\n") + "\n"


def with_block(text: str, content: str, page: Path = README) -> str:
    """The page's text with its block replaced by `content`."""
    block(text, page)
    i, j = text.find(BEGIN) + len(BEGIN), text.find(END)
    return text[:i] + "\n" + content.strip("\n") + "\n" + text[j:]


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    folder = Path(argv[0]) if argv else paths.results_dir("paper")
    table = folder / "table.md"
    if not table.is_file():
        raise UsmforceError(f"{table}: no such file; run `usmforce suite paper` (make run) first")
    for page, content in page_parts(table.read_text()).items():
        page.write_text(with_block(page.read_text(), content, page))
        print(f"wrote the results block of {page} from {table}")
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except UsmforceError as exc:
        print(f"usmforce.tools.readme_results: error: {exc}", file=sys.stderr)
        raise SystemExit(2)
