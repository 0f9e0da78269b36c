"""Which catalogued files a data root holds intact (``jaxpose data status``)."""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from jaxpose.data.catalogue import CatalogueFile, sha256_of

__all__ = ["FileState", "FileStatus", "check_files"]


class FileState(enum.Enum):
    """The state of one catalogued file under a data root."""

    PRESENT = "present"
    MISSING = "missing"
    MISMATCH = "checksum mismatch"


@dataclass(frozen=True)
class FileStatus:
    """One catalogued file (``path`` relative to the data root) and its :class:`FileState`."""

    path: str
    state: FileState


def check_files(files: Sequence[CatalogueFile], root: str | Path) -> tuple[FileStatus, ...]:
    """The state of each of ``files`` under ``root`` (a missing ``root`` holds none of them).

    A file is present only when its sha256 is the catalogue's; a file that exists with other
    bytes (edited, truncated, another release) is a mismatch.
    """
    root = Path(root).expanduser()
    statuses = []
    for file in files:
        path = root / file.path
        if not path.is_file():
            state = FileState.MISSING
        elif sha256_of(path) != file.sha256:
            state = FileState.MISMATCH
        else:
            state = FileState.PRESENT
        statuses.append(FileStatus(file.path, state))
    return tuple(statuses)
