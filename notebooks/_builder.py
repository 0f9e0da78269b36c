"""Shared by the ``build_*.py`` notebook builders: cells as plain Python, executed on build.

Each builder appends its cells with :meth:`Cells.md` / :meth:`Cells.code` and calls
:meth:`Cells.build`, which executes them in a fresh kernel (working directory ``notebooks/``)
and writes the notebook with its outputs through a temporary file and a rename.
"""

from pathlib import Path

import nbformat
from nbclient import NotebookClient


class Cells:
    """An ordered list of ``("md" | "code", source)`` cells."""

    def __init__(self) -> None:
        self.cells: list[tuple[str, str]] = []

    def md(self, text: str) -> None:
        """Append a markdown cell."""
        self.cells.append(("md", text))

    def code(self, text: str) -> None:
        """Append a code cell."""
        self.cells.append(("code", text))

    def build(self, path: Path, timeout: int = 1200) -> None:
        """Execute the cells in a fresh kernel and write the notebook to ``path``."""
        nb = nbformat.v4.new_notebook()
        nb.cells = [
            nbformat.v4.new_markdown_cell(src) if kind == "md" else nbformat.v4.new_code_cell(src)
            for kind, src in self.cells
        ]
        nb.metadata["kernelspec"] = {
            "name": "python3",
            "display_name": "Python 3",
            "language": "python",
        }
        client = NotebookClient(
            nb, timeout=timeout, kernel_name="python3",
            resources={"metadata": {"path": str(path.parent)}},
        )  # fmt: skip
        client.execute()
        tmp = path.with_suffix(".ipynb.tmp")
        nbformat.write(nb, tmp)
        tmp.replace(path)
