"""Every walkthrough in notebooks/ executes from a clean kernel without errors."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))
# The assembly notebook runs in the xdist group of the parser's tests, after them: its kernel
# loads their registration programs from the run's compilation cache (tests/conftest.py).
PROGRAM_GROUPS = {"assembly.ipynb": "assembly_programs"}
DATA_NOTEBOOKS = {"body_and_world.ipynb"}  # reads the real mocap clips


def _marks(name: str) -> list:
    marks = [pytest.mark.xdist_group(PROGRAM_GROUPS.get(name, __name__))]
    return marks + [pytest.mark.requires_data] if name in DATA_NOTEBOOKS else marks


def test_there_are_notebooks():
    assert NOTEBOOKS


@pytest.mark.slow
@pytest.mark.parametrize(
    "path",
    [pytest.param(p, id=p.name, marks=_marks(p.name)) for p in NOTEBOOKS],
)
def test_notebook_executes(path, monkeypatch):
    monkeypatch.setenv("JAXPOSE_QUICK", "1")  # the kernel inherits it: the quick configuration
    nb = nbformat.read(path, as_version=4)
    NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    ).execute()
    errors = [
        o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"
    ]
    assert not errors
    figures = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if "image/png" in o.get("data", {})
    ]
    assert figures, "a walkthrough shows its results as figures"
