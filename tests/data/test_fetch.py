"""`jaxpose data fetch` against a local server: verified, atomic, resumable, clear on failure."""

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from jaxpose import cli
from jaxpose.data import FetchError, check_files, data_root, fetch_files, load_catalogue

REPO_ROOT = Path(__file__).resolve().parents[2]


def _serve_all(server, catalogue, bodies):
    for file in catalogue.files:
        server.serve(file, bodies[file.path])


def _leftovers(root: Path) -> list[str]:
    """Everything under ``root`` (none if it is gone)."""
    return sorted(str(p.relative_to(root)) for p in root.rglob("*")) if root.exists() else []


def test_fetches_every_file_with_its_checksum_and_reports_progress(
    data_server, small_catalogue, tmp_path
):
    catalogue, bodies = small_catalogue
    _serve_all(data_server, catalogue, bodies)
    calls = []
    summary = fetch_files(catalogue.files, tmp_path / "root", mirror=data_server.url,
                          progress=lambda done, total: calls.append((done, total)))  # fmt: skip
    for path, body in bodies.items():
        assert (tmp_path / "root" / path).read_bytes() == body
    assert sorted(summary.fetched) == sorted(bodies) and summary.skipped == ()
    total = sum(map(len, bodies.values()))
    assert calls[-1] == (total, total) and summary.downloaded_bytes == total
    assert not list((tmp_path / "root").rglob("*.part"))
    # a second run finds everything in place and asks the server for nothing
    data_server.requests.clear()
    again = fetch_files(catalogue.files, tmp_path / "root", mirror=data_server.url)
    assert again.fetched == () and sorted(again.skipped) == sorted(bodies)
    assert data_server.requests == []


def test_urls_follow_the_raw_github_layout(small_catalogue):
    file = small_catalogue[0].files[0]
    assert file.url() == "https://raw.githubusercontent.com/someone/some-repo/abc1234/src/a.bvh"
    assert file.url("http://host/m/") == "http://host/m/someone/some-repo/abc1234/src/a.bvh"


def test_corrupted_download_names_both_checksums_and_leaves_nothing(
    data_server, small_catalogue, tmp_path
):
    catalogue, bodies = small_catalogue
    file = catalogue.files[0]
    bad = bytearray(bodies[file.path])
    bad[100] ^= 0xFF
    data_server.serve(file, bytes(bad))
    with pytest.raises(FetchError) as info:
        fetch_files([file], tmp_path / "root", mirror=data_server.url)
    message = str(info.value)
    assert file.sha256 in message and hashlib.sha256(bad).hexdigest() in message
    assert "\n" not in message
    assert _leftovers(tmp_path / "root") == []


def test_missing_file_names_its_url_and_leaves_nothing(data_server, small_catalogue, tmp_path):
    catalogue, _ = small_catalogue
    file = catalogue.files[1]
    with pytest.raises(FetchError, match="HTTP 404") as info:
        fetch_files([file], tmp_path / "root", mirror=data_server.url)
    assert file.url(data_server.url) in str(info.value)
    assert _leftovers(tmp_path / "root") == []


def test_resume_asks_only_for_the_missing_tail(data_server, small_catalogue, tmp_path):
    catalogue, bodies = small_catalogue
    file = catalogue.files[0]
    body = bodies[file.path]
    data_server.serve(file, body)
    target = tmp_path / file.path
    target.parent.mkdir(parents=True)
    part = target.with_name(target.name + ".part")
    part.write_bytes(body[:4000])
    fetch_files([file], tmp_path, mirror=data_server.url)
    assert target.read_bytes() == body and not part.exists()
    ((_, wanted, sent),) = data_server.requests
    assert wanted == "bytes=4000-" and sent == len(body) - 4000


def test_resume_from_a_server_that_ignores_ranges_starts_over(
    data_server, small_catalogue, tmp_path
):
    catalogue, bodies = small_catalogue
    file = catalogue.files[0]
    data_server.serve(file, bodies[file.path])
    data_server.honour_range = False
    target = tmp_path / file.path
    target.parent.mkdir(parents=True)
    target.with_name(target.name + ".part").write_bytes(bodies[file.path][:4000])
    fetch_files([file], tmp_path, mirror=data_server.url)
    assert target.read_bytes() == bodies[file.path]
    assert [sent for _, _, sent in data_server.requests] == [len(bodies[file.path])]


@pytest.mark.parametrize("part_bytes", [b"garbage" * 10, b"x" * 20_000], ids=["wrong", "too-long"])
def test_a_bad_part_is_replaced_by_a_full_download(
    data_server, small_catalogue, tmp_path, part_bytes
):
    catalogue, bodies = small_catalogue
    file = catalogue.files[0]
    data_server.serve(file, bodies[file.path])
    target = tmp_path / file.path
    target.parent.mkdir(parents=True)
    target.with_name(target.name + ".part").write_bytes(part_bytes)
    fetch_files([file], tmp_path, mirror=data_server.url)
    assert target.read_bytes() == bodies[file.path]
    assert _leftovers(target.parent) == [target.name]


def test_a_file_with_wrong_bytes_is_replaced(data_server, small_catalogue, tmp_path):
    catalogue, bodies = small_catalogue
    _serve_all(data_server, catalogue, bodies)
    edited = tmp_path / catalogue.files[2].path
    edited.parent.mkdir(parents=True)
    edited.write_bytes(b"edited by hand")
    summary = fetch_files(catalogue.files, tmp_path, mirror=data_server.url)
    assert edited.read_bytes() == bodies[catalogue.files[2].path]
    assert catalogue.files[2].path in summary.fetched


def _use_catalogue(monkeypatch, catalogue):
    monkeypatch.setattr(cli, "load_catalogue", lambda: catalogue)


def test_cli_only_fetches_one_group(data_server, small_catalogue, tmp_path, monkeypatch, capsys):
    catalogue, bodies = small_catalogue
    _serve_all(data_server, catalogue, bodies)
    _use_catalogue(monkeypatch, catalogue)
    argv = ["data", "fetch", "--to", str(tmp_path), "--only", "middlebury",
            "--mirror", data_server.url, "--quiet"]  # fmt: skip
    assert cli.main(argv) == 0
    assert _leftovers(tmp_path) == ["middlebury_mview", "middlebury_mview/ring",
                                    "middlebury_mview/ring/c.txt"]  # fmt: skip
    out = capsys.readouterr().out
    assert "fetched 1 files" in out and "middlebury: test views; test licence" in out


def test_cli_errors_are_one_line_exit_2(data_server, small_catalogue, tmp_path, monkeypatch,
                                        capsys):  # fmt: skip
    catalogue, bodies = small_catalogue
    _use_catalogue(monkeypatch, catalogue)
    corrupt, missing = catalogue.files[0], catalogue.files[1]
    data_server.serve(corrupt, bodies[corrupt.path][:-1])
    argv = ["data", "fetch", "--to", str(tmp_path / "d"), "--mirror", data_server.url, "--quiet"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("jaxpose data: error: cmu_mocap/bvh_x/a.bvh: sha256 mismatch")
    assert len(err.splitlines()) == 1
    data_server.serve(corrupt, bodies[corrupt.path])  # now the next file is the missing one
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"jaxpose data: error: {missing.url(data_server.url)}: HTTP 404 Not Found"
    assert _leftovers(tmp_path / "d") == ["cmu_mocap", "cmu_mocap/bvh_x", "cmu_mocap/bvh_x/a.bvh"]


def test_cli_unreachable_mirror_is_one_line_exit_2(tmp_path, capsys):
    """Port 9 (discard) has no HTTP server: the connection is refused."""
    argv = ["data", "fetch", "--to", str(tmp_path), "--only", "middlebury",
            "--mirror", "http://127.0.0.1:9", "--quiet"]  # fmt: skip
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "http://127.0.0.1:9/" in err
    assert _leftovers(tmp_path) == []


@pytest.mark.requires_data
@pytest.mark.slow
def test_fetched_cmu_group_runs_the_data_tests(data_server, tmp_path):
    """End to end: the real CMU files, served locally in GitHub's layout, fetched by the CLI
    into an empty folder, are a data root on which a data test module passes without skips."""
    cmu = load_catalogue().select("cmu")
    for file in cmu:
        data_server.serve(file, (data_root() / file.path).read_bytes())
    dest = tmp_path / "data"
    argv = ["data", "fetch", "--to", str(dest), "--only", "cmu", "--mirror", data_server.url]
    assert cli.main(argv + ["--quiet"]) == 0
    assert all(s.state.value == "present" for s in check_files(cmu, dest))
    env = dict(os.environ, JAXPOSE_DATA=str(dest), JAXPOSE_REQUIRE_DATA="1")
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist",
         "-rs", "tests/body/test_bvh.py"],
        cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert " passed" in run.stdout and "skipped" not in run.stdout
