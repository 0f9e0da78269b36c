"""The README's Python quickstart blocks run as written, so they cannot rot.

Each fenced ``python`` block of README.md is executed in a fresh namespace in a temporary working
folder (the assembly block writes its videos there). The block that trains the assembly parser
compiles the registration programs and is marked slow; it joins the ``assembly_programs`` group,
whose tests share those compiled programs.
"""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"^```python\n(.*?)^```$", README.read_text(), flags=re.M | re.S)


def _param(index: int, code: str):
    if "AssemblyModel" in code:
        marks = [pytest.mark.slow, pytest.mark.xdist_group("assembly_programs")]
        return pytest.param(code, marks=marks, id=f"block{index}-assembly")
    return pytest.param(code, id=f"block{index}")


def test_the_readme_is_a_short_guide_with_a_quickstart_for_the_parser_and_the_engines():
    assert len(README.read_text().splitlines()) <= 150
    assert len(BLOCKS) >= 2
    assert any("AssemblyModel" in code for code in BLOCKS)


@pytest.mark.parametrize("code", [_param(i, code) for i, code in enumerate(BLOCKS)])
def test_quickstart_block_runs(code, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md (python block)", "exec"), {"__name__": "readme_quickstart"})
    assert capsys.readouterr().out.strip(), "a quickstart block should print its result"
