"""Derive ``catalogue.json`` from the data root's provenance table and checksum manifest.

The data root's ``README.md`` names, for every third-party file, the GitHub repository, the
(abbreviated) commit and the path it was copied from: one table row per CMU file, its last cell
such as ``rosiearasa/animation-toolkit @2226d40 : `motions/10/10_01.bvh` ``, where ``same`` or a
repository's short name refer back to an earlier row; and one ``**Source repo:**`` line for the
Middlebury folder, copied whole. ``MANIFEST.sha256`` gives each file's sha256 and the files
themselves their sizes. The team's own notes and the source repositories' renamed READMEs have
no published path and are left out (:data:`UNPUBLISHED`); any other manifest entry without a
source is an error, so the catalogue cannot silently miss a file.

Run it where a complete data root is (``python -m jaxpose.data.build_catalogue --data DIR``)
after the data root's provenance changes; ``--check`` only compares with the shipped file.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from jaxpose.data.catalogue import Catalogue, CatalogueFile, DataGroup
from jaxpose.data.root import data_root

__all__ = ["GROUPS", "UNPUBLISHED", "build_catalogue", "main"]

GROUPS = (
    DataGroup(
        name="cmu",
        folder="cmu_mocap",
        title="CMU Graphics Lab Motion Capture Database (mocap.cs.cmu.edu): BVH, ASF/AMC, C3D",
        licence="free for research; may ship inside products but not be resold, even converted; "
        "acknowledge mocap.cs.cmu.edu (NSF EIA-0196217)",
    ),
    DataGroup(
        name="middlebury",
        folder="middlebury_mview",
        title="Middlebury multi-view stereo, dinoSparseRing (Seitz et al., CVPR 2006)",
        licence="no explicit licence; research use, citing Seitz et al., CVPR 2006",
    ),
)

UNPUBLISHED = re.compile(r"^(README\.md|assembly_rig\.md|verify_data\.py|.*/SOURCE_README_[^/]+)$")
"""Manifest entries with no published source: the team's notes and checker, and the source
repositories' READMEs, which the data root keeps renamed beside the files."""

_REPO = re.compile(r"^(?P<repo>[\w.-]+(?:/[\w.-]+)?)(?: @(?P<commit>[0-9a-f]{7,40}))?$")
_FOLDER_SOURCE = re.compile(r"\*\*Source repo:\*\* (?P<repo>\S+) @(?P<commit>[0-9a-f]{7,40}), "
                            r"folder `(?P<folder>[^`]+)/`")  # fmt: skip


def _read_manifest(path: Path) -> dict[str, str]:
    entries = {}
    for line in path.read_text("utf-8").splitlines():
        if line.strip():
            digest, name = line.split(maxsplit=1)
            entries[name.lstrip("*")] = digest
    return entries


def _table_sources(readme: str) -> dict[str, tuple[str, str, str]]:
    """``{data path: (repo, commit, source path)}`` from the CMU provenance table rows."""
    known: dict[str, tuple[str, str]] = {}  # full and short repo name -> (full name, commit)
    previous: tuple[str, str] | None = None
    sources = {}
    for line in readme.splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) < 2 or " : `" not in cells[-1]:
            continue
        spec, paths = cells[-1].split(" : ", 1)
        if spec in ("same", "same repo"):
            if previous is None:
                raise ValueError(f"data README: {spec!r} before any repository: {line}")
            repo, commit = previous
        else:
            match = _REPO.match(spec)
            if match is None:
                raise ValueError(f"data README: cannot read the source {spec!r}: {line}")
            name, commit = match["repo"], match["commit"]
            if name in known:
                repo, known_commit = known[name]
                if commit not in (None, known_commit):
                    raise ValueError(f"data README: {name} at two commits: {line}")
                commit = known_commit
            elif "/" in name and commit is not None:
                repo = name
            else:
                raise ValueError(f"data README: repository {name!r} named before its commit")
            known[repo] = known[repo.split("/")[1]] = (repo, commit)
        previous = (repo, commit)
        targets = re.findall(r"`([^`]+)`", cells[0])
        originals = re.findall(r"`([^`]+)`", paths)
        if len(targets) != len(originals):
            raise ValueError(f"data README: {len(targets)} files but {len(originals)} sources")
        target_dir = targets[0].rpartition("/")[0]
        source_dir = originals[0].rpartition("/")[0]
        for i, (target, original) in enumerate(zip(targets, originals, strict=True)):
            if i > 0:  # `asf_amc/01.asf` + `01_01.amc`: later names share the first one's folder
                target = f"{target_dir}/{target}" if target_dir else target
                original = f"{source_dir}/{original}" if source_dir else original
            sources[f"cmu_mocap/{target}"] = (repo, commit, original)
    return sources


def build_catalogue(root: Path) -> Catalogue:
    """The catalogue of the data root ``root`` (its README, manifest and files)."""
    readme = (root / "README.md").read_text("utf-8")
    manifest = _read_manifest(root / "MANIFEST.sha256")
    sources = _table_sources(readme)
    for match in _FOLDER_SOURCE.finditer(readme):
        prefix = f"middlebury_mview/{match['folder']}/"
        for name in manifest:
            if name.startswith(prefix):
                source_path = f"{match['folder']}/{name.removeprefix(prefix)}"
                sources[name] = (match["repo"], match["commit"], source_path)
    unknown = sorted(set(sources) - set(manifest))
    if unknown:
        raise ValueError(f"data README names files the manifest lacks: {unknown}")
    unsourced = sorted(n for n in manifest if n not in sources and not UNPUBLISHED.match(n))
    if unsourced:
        raise ValueError(f"manifest files with no source in the data README: {unsourced}")
    group_of = {group.folder: group.name for group in GROUPS}
    files = tuple(
        CatalogueFile(
            path=name,
            group=group_of[name.split("/")[0]],
            repo=repo,
            commit=commit,
            source_path=source_path,
            sha256=manifest[name],
            size=(root / name).stat().st_size,
        )
        for name, (repo, commit, source_path) in sorted(sources.items())
    )
    return Catalogue(GROUPS, files)


def catalogue_text(catalogue: Catalogue) -> str:
    """The JSON text of ``catalogue`` as shipped (one field per line, trailing newline)."""
    return json.dumps(catalogue.to_json(), indent=1) + "\n"


def main(argv: list[str] | None = None) -> int:
    shipped = Path(__file__).with_name("catalogue.json")
    parser = argparse.ArgumentParser(prog="python -m jaxpose.data.build_catalogue",
                                     description=__doc__.splitlines()[0])  # fmt: skip
    parser.add_argument("--data", type=Path, help="complete data root (default: the data root)")
    parser.add_argument("--out", type=Path, default=shipped, help=f"default {shipped}")
    parser.add_argument("--check", action="store_true", help="only compare with --out")
    args = parser.parse_args(argv)
    text = catalogue_text(build_catalogue(args.data or data_root()))
    if args.check:
        same = args.out.is_file() and args.out.read_text("utf-8") == text
        print(f"{args.out}: {'up to date' if same else 'differs from the data README'}")
        return 0 if same else 1
    args.out.write_text(text, "utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
