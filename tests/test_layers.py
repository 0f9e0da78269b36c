"""The layers of DESIGN.md hold: the import-linter contracts of ``.importlinter`` pass on the
package and break on a deliberately wrong import in a copy of it."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / ".importlinter"


def _lint(cwd: Path) -> subprocess.CompletedProcess:
    """``lint-imports`` on the ``jaxpose`` package found first on the path from ``cwd``."""
    run = "import sys; from importlinter.cli import lint_imports_command as c; sys.exit(c())"
    command = [sys.executable, "-c", run, "--config", str(CONFIG), "--no-cache"]
    env = {**os.environ, "PYTHONPATH": str(cwd)}
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_the_package_keeps_every_contract():
    result = _lint(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "2 kept, 0 broken" in result.stdout


@pytest.mark.parametrize(
    "module, bad_import, broken",
    [
        # render is below assembly: the old cycle, render building boxes from assembly states
        ("render/templates.py", "import jaxpose.assembly.state", "Layers"),
        # an estimator reading its input through the test world
        ("methods/assembly/fusion.py", "import jaxpose.synth.blocks", "Layers"),
        # io is below synth; core is at the bottom
        ("core/hmm.py", "import jaxpose.io.block_video", "Layers"),
        # synth may stand above render in the layers but must never use it (honest world)
        ("synth/top_faces.py", "import jaxpose.render.templates", "The test world"),
    ],
)
def test_a_wrong_import_breaks_a_contract(tmp_path, module, bad_import, broken):
    ignore = shutil.ignore_patterns("__pycache__")
    shutil.copytree(ROOT / "jaxpose", tmp_path / "jaxpose", ignore=ignore)
    path = tmp_path / "jaxpose" / module
    path.write_text(path.read_text() + f"\n{bad_import}  # deliberately wrong\n")
    result = _lint(tmp_path)
    assert result.returncode != 0, result.stdout
    assert f"{broken}" in result.stdout and "BROKEN" in result.stdout, result.stdout
    assert bad_import.split()[-1] in result.stdout  # the report names the offending import
