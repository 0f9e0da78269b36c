"""The shipped catalogue: derived from the data root's provenance, one entry per data file."""

import json

import pytest

from jaxpose.data import Catalogue, data_root, load_catalogue
from jaxpose.data.build_catalogue import build_catalogue, catalogue_text, main


def test_shipped_catalogue_covers_both_groups_with_pinned_sources():
    catalogue = load_catalogue()
    assert [g.name for g in catalogue.groups] == ["cmu", "middlebury"]
    for group in catalogue.groups:
        files = catalogue.select(group.name)
        assert files and all(f.path.startswith(group.folder + "/") for f in files)
    assert len(catalogue.select("cmu")) + len(catalogue.select("middlebury")) == len(
        catalogue.files
    )
    for file in catalogue.files:
        assert len(file.sha256) == 64 and int(file.sha256, 16) >= 0
        assert len(file.commit) >= 7 and int(file.commit, 16) >= 0
        assert file.repo.count("/") == 1 and file.size > 0
    paths = [f.path for f in catalogue.files]
    assert len(set(paths)) == len(paths)
    # the ASF/AMC pair of trial 01_01 shares one source folder; the Middlebury ring is whole
    (amc,) = [f for f in catalogue.files if f.path == "cmu_mocap/asf_amc/01_01.amc"]
    assert (amc.repo, amc.commit, amc.source_path) == (
        "facebookresearch/fairmotion", "e400e56", "tests/data/01_01.amc"
    )  # fmt: skip
    ring = [f for f in catalogue.select("middlebury") if f.path.endswith(".png")]
    assert len(ring) == 16 and {f.repo for f in ring} == {"maximm8/VisualHull"}


def test_unknown_group_and_format_are_rejected():
    catalogue = load_catalogue()
    with pytest.raises(ValueError, match="unknown data group 'kinect'"):
        catalogue.select("kinect")
    payload = catalogue.to_json()
    assert Catalogue.from_json(json.loads(json.dumps(payload))) == catalogue
    with pytest.raises(ValueError, match="format 2"):
        Catalogue.from_json({**payload, "format": 2})


@pytest.mark.requires_data
def test_builder_reproduces_the_shipped_catalogue_from_the_data_readme(tmp_path, capsys):
    assert build_catalogue(data_root()) == load_catalogue()
    out = tmp_path / "catalogue.json"
    assert main(["--out", str(out)]) == 0
    assert out.read_text() == catalogue_text(load_catalogue())
    assert main(["--out", str(out), "--check"]) == 0
    out.write_text("{}")
    assert main(["--out", str(out), "--check"]) == 1
    assert "differs" in capsys.readouterr().out


@pytest.mark.requires_data
def test_builder_refuses_a_manifest_file_without_a_source(tmp_path):
    root = data_root()
    for name in ("README.md", "MANIFEST.sha256"):
        (tmp_path / name).write_text((root / name).read_text())
    readme = tmp_path / "README.md"
    readme.write_text("\n".join(line for line in readme.read_text().splitlines()
                                if "`bvh_daz/88_07.bvh`" not in line))  # fmt: skip
    unsourced = r"no source in the data README: \['cmu_mocap/bvh_daz/88_07.bvh'\]"
    with pytest.raises(ValueError, match=unsourced):
        build_catalogue(tmp_path)
