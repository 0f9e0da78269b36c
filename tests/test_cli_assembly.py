"""``jaxpose assembly``: the demo end to end, and bad input as one line with exit code 2."""

import json

import pytest

from jaxpose import cli


@pytest.mark.slow
@pytest.mark.xdist_group("assembly_programs")  # with the parser's tests (tests/conftest.py)
def test_demo_decodes_the_tower(tmp_path, capsys):
    out, report = tmp_path / "overlays", tmp_path / "parse.json"
    assert cli.main(["assembly", "--demo", "--json", str(report), "--out", str(out)]) == 0
    summary = json.loads(report.read_text())
    edges = [len(run["edges"]) for run in summary["sequence"]]
    assert edges == [0, 1, 2, 3]  # the tower is built one block at a time from the empty state
    assert sorted(p.name for p in out.iterdir()) == [f"overlay_{f:06d}.png"
                                                     for f in summary["frames"]]  # fmt: skip
    assert "blocks joined" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["assembly"], "VIDEO_DIR and --train"),
        (["assembly", "/no/such/video", "--train", "/no/such/train"], "/no/such/video"),
        (["assembly", "--demo", "--modality", "thermal"], "invalid choice"),
    ],
)
def test_bad_input_is_one_line_exit_2(argv, message, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
