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


def test_demo_prints_every_system(capsys):
    assert cli.main(["demo"]) == 0
    out = capsys.readouterr().out
    for system in cli.SYSTEMS:
        assert system.command in out and system.paper in out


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


def test_console_script_runs():
    proc = subprocess.run([sys.executable, "-m", "jaxpose.cli", "demo"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "paper" in proc.stdout
