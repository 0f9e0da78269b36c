"""`jaxpose data status`: present, missing or checksum mismatch per file; 0 only if complete."""

import pytest

from jaxpose import cli
from jaxpose.data import FileState, check_files, load_catalogue


@pytest.fixture
def root(small_catalogue, tmp_path):
    """A data root holding every file of the small catalogue."""
    _, bodies = small_catalogue
    for path, body in bodies.items():
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_bytes(body)
    return tmp_path


def test_states_of_present_missing_and_edited_files(small_catalogue, root):
    catalogue, _ = small_catalogue
    first, second, third = catalogue.files
    assert {s.state for s in check_files(catalogue.files, root)} == {FileState.PRESENT}
    (root / first.path).unlink()
    (root / second.path).write_bytes((root / second.path).read_bytes()[:-1])  # truncated
    states = {s.path: s.state for s in check_files(catalogue.files, root)}
    assert states == {first.path: FileState.MISSING, second.path: FileState.MISMATCH,
                      third.path: FileState.PRESENT}  # fmt: skip
    assert {s.state for s in check_files(catalogue.files, root / "absent")} == {FileState.MISSING}


def test_cli_exit_codes_and_summary(small_catalogue, root, monkeypatch, capsys):
    catalogue, _ = small_catalogue
    monkeypatch.setattr(cli, "load_catalogue", lambda: catalogue)
    assert cli.main(["data", "status", "--root", str(root)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1] == f"{root}: 3 of 3 files present, 0 missing, 0 checksum mismatch"
    assert all(line.startswith("present ") for line in lines[:-1]) and len(lines) == 4

    (root / catalogue.files[2].path).write_bytes(b"edited")
    assert cli.main(["data", "status", "--root", str(root)]) == 1
    out = capsys.readouterr().out
    assert f"checksum mismatch  {catalogue.files[2].path}" in out
    assert out.splitlines()[-1].endswith(
        "2 of 3 files present, 0 missing, 1 checksum mismatch; run `jaxpose data fetch`"
    )
    assert cli.main(["data", "status", "--root", str(root), "--only", "cmu"]) == 0
    assert "2 of 2 files present" in capsys.readouterr().out

    assert cli.main(["data", "status", "--root", str(root / "absent")]) == 1
    assert "0 of 3 files present, 3 missing" in capsys.readouterr().out


def test_cli_without_a_data_root_reports_all_missing(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("JAXPOSE_DATA", str(tmp_path / "nothing"))
    n = len(load_catalogue().files)
    assert cli.main(["data", "status"]) == 1
    out = capsys.readouterr().out.splitlines()
    assert out[-1].startswith(f"{tmp_path / 'nothing'}: 0 of {n} files present, {n} missing")


@pytest.mark.requires_data
def test_the_data_root_is_complete():
    assert cli.main(["data", "status"]) == 0
