"""The data catalogue: every third-party file of the data root and where it is published.

Each file was copied byte for byte out of a public GitHub repository; the catalogue pins it to
that repository's commit, so ``https://raw.githubusercontent.com/{repo}/{commit}/{source_path}``
names exactly the bytes whose sha256 it records. The shipped ``catalogue.json`` is derived from
the data root's provenance table and checksum manifest by :mod:`jaxpose.data.build_catalogue`;
it is package data, so a clone without any data knows what to fetch.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from urllib.parse import quote

__all__ = [
    "DEFAULT_MIRROR",
    "Catalogue",
    "CatalogueFile",
    "DataGroup",
    "load_catalogue",
    "sha256_of",
]

DEFAULT_MIRROR = "https://raw.githubusercontent.com"
"""Where ``{repo}/{commit}/{path}`` resolves to a repository's file at a commit."""

_FORMAT = 1


@dataclass(frozen=True)
class DataGroup:
    """One data set of the root: its name for ``--only``, its folder and its terms of use."""

    name: str
    folder: str
    title: str
    licence: str


@dataclass(frozen=True)
class CatalogueFile:
    """One file of the data root.

    ``path`` is relative to the data root (POSIX separators); ``repo`` (``owner/name``),
    ``commit`` (as abbreviated in the provenance) and ``source_path`` locate the published bytes;
    ``sha256`` (hex) and ``size`` (bytes) are those of the file in the data root.
    """

    path: str
    group: str
    repo: str
    commit: str
    source_path: str
    sha256: str
    size: int

    def url(self, mirror: str = DEFAULT_MIRROR) -> str:
        """The file's address under ``mirror`` (a base URL laid out as raw.githubusercontent)."""
        return f"{mirror.rstrip('/')}/{self.repo}/{self.commit}/{quote(self.source_path)}"


@dataclass(frozen=True)
class Catalogue:
    """The data groups and their files, in the order the catalogue lists them."""

    groups: tuple[DataGroup, ...]
    files: tuple[CatalogueFile, ...]

    def select(self, only: str | None = None) -> tuple[CatalogueFile, ...]:
        """Every file, or those of group ``only`` (``ValueError`` naming the groups if unknown)."""
        if only is None:
            return self.files
        names = [group.name for group in self.groups]
        if only not in names:
            raise ValueError(f"--only: unknown data group {only!r}; choose from {names}")
        return tuple(f for f in self.files if f.group == only)

    def to_json(self) -> dict:
        """The catalogue as the JSON object that :func:`load_catalogue` reads."""
        return {
            "format": _FORMAT,
            "groups": [vars(group) for group in self.groups],
            "files": [vars(file) for file in self.files],
        }

    @classmethod
    def from_json(cls, payload: dict) -> Catalogue:
        if payload.get("format") != _FORMAT:
            found = payload.get("format")
            raise ValueError(f"data catalogue: format {found!r}, expected {_FORMAT}")
        groups = tuple(DataGroup(**group) for group in payload["groups"])
        files = tuple(CatalogueFile(**file) for file in payload["files"])
        known = {group.name for group in groups}
        for file in files:
            if file.group not in known:
                raise ValueError(f"data catalogue: {file.path} is in unknown group {file.group!r}")
        return cls(groups, files)


def load_catalogue(path: str | Path | None = None) -> Catalogue:
    """The catalogue at ``path``, by default the one shipped with jaxpose."""
    if path is None:
        text = resources.files("jaxpose.data").joinpath("catalogue.json").read_text("utf-8")
    else:
        text = Path(path).read_text("utf-8")
    return Catalogue.from_json(json.loads(text))


def sha256_of(path: Path) -> str:
    """Hex sha256 of the file at ``path``."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()
