"""The jaxpose command line: help, version, demo, and one-line errors with exit code 2."""

import subprocess
import sys

import pytest

from jaxpose import __version__, cli


def test_version(capsys):
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"jaxpose {__version__}"


def test_help_lists_demo(capsys):
    assert cli.main(["--help"]) == 0
    assert "demo" in capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.xdist_group("assembly_programs")  # runs the parser: share its compiled programs
def test_demo_runs_every_landed_system_on_its_scene(capsys):
    assert cli.main(["demo"]) == 0
    lines = capsys.readouterr().out.splitlines()
    for system in cli.SYSTEMS:
        (row,) = [line for line in lines if line.startswith(f"{system.command} ")]
        assert system.paper in row
        if system.scene is None:
            assert row.rstrip().endswith(" -")
    # the tower is built one block at a time and every keyframe decodes to its true state
    (assembly,) = [line for line in lines if line.startswith("assembly ")]
    assert "4 keyframes of a tower build: state acc 100%, edge prec 100%" in assembly


@pytest.mark.parametrize("argv", [["no-such-command"], ["demo", "--no-such-flag"]])
def test_usage_error_is_one_line_exit_2(argv, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error" in err


def test_value_error_becomes_one_line(monkeypatch, capsys):
    def broken(args):
        raise ValueError("images: expected shape (H, W, 3), got (4,)\nsecond line")

    monkeypatch.setattr(cli, "_demo", broken)
    assert cli.main(["demo"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "jaxpose demo: error: images: expected shape (H, W, 3), got (4,)"


def test_module_entry_point_runs():
    # ``python -m jaxpose.cli`` reaches main(); the demo itself is tested above (it takes a minute)
    proc = subprocess.run([sys.executable, "-m", "jaxpose.cli", "--version"],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"jaxpose {__version__}"


def test_help_lists_the_data_commands(capsys):
    assert cli.main(["data", "--help"]) == 0
    out = capsys.readouterr().out
    assert "status" in out and "fetch" in out
