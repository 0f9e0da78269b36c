"""The data root lookup: JAXPOSE_DATA when set (and only it), else ../shared/data."""

from pathlib import Path

import pytest

import jaxpose
from jaxpose.data import data_path, data_root, default_data_root


def test_jaxpose_data_is_the_root_when_set(monkeypatch, tmp_path):
    (tmp_path / "cmu_mocap").mkdir()
    monkeypatch.setenv("JAXPOSE_DATA", str(tmp_path))
    assert data_root() == tmp_path.resolve() == default_data_root().resolve()
    assert data_path("cmu_mocap") == tmp_path.resolve() / "cmu_mocap"
    with pytest.raises(FileNotFoundError, match="c3d does not exist under the jaxpose data root"):
        data_path("cmu_mocap", "c3d")


def test_a_missing_jaxpose_data_is_not_replaced_by_the_default(monkeypatch, tmp_path):
    monkeypatch.setenv("JAXPOSE_DATA", str(tmp_path / "absent"))
    message = r"looked in [^,]*absent\); run `jaxpose data fetch`"
    with pytest.raises(FileNotFoundError, match=message):
        data_root()
    assert default_data_root() == tmp_path / "absent"


def test_default_is_shared_data_beside_the_repository(monkeypatch):
    monkeypatch.delenv("JAXPOSE_DATA", raising=False)
    repository = Path(jaxpose.__file__).resolve().parents[1]
    assert default_data_root() == repository.parent / "shared" / "data"
