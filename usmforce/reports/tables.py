"""The one Markdown table writer, and the number formats of the project's tables."""
from __future__ import annotations

#: How the master orders are named in tables, and the run-id suffix a suite gives each order.
MODE_LABEL = {"gauss-seidel": "GS", "jacobi": "Jacobi"}
MODE_SUFFIX = {"gauss-seidel": "", "jacobi": "_jacobi"}


def markdown_table(header, rows) -> list[str]:
    """Lines of a Markdown table; a cell's '|' becomes '/' and line breaks become spaces."""
    def cell(v) -> str:
        return str(v).replace("|", "/").replace("\n", " ")
    lines = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return lines


def mn(v) -> str:
    """A force in N as mN with three significant figures (100 mN and more: whole mN); None: '-'."""
    if v is None:
        return "-"
    x = v * 1e3
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:#.3g}"
