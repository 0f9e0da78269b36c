"""The data root and the commands that fill and check it (DESIGN.md, "Contracts": data root).

``data_root`` / ``data_path`` locate the third-party data (``$JAXPOSE_DATA`` or
``../shared/data``); the shipped catalogue pins every file to its public source and sha256;
``check_files`` and ``fetch_files`` back ``jaxpose data status`` and ``jaxpose data fetch``.
It imports no other jaxpose subpackage, so every layer may use it.
"""

from jaxpose.data.catalogue import (
    DEFAULT_MIRROR,
    Catalogue,
    CatalogueFile,
    DataGroup,
    load_catalogue,
    sha256_of,
)
from jaxpose.data.fetch import FetchError, FetchSummary, fetch_files
from jaxpose.data.root import data_path, data_root, default_data_root
from jaxpose.data.status import FileState, FileStatus, check_files

__all__ = [
    "DEFAULT_MIRROR",
    "Catalogue",
    "CatalogueFile",
    "DataGroup",
    "FetchError",
    "FetchSummary",
    "FileState",
    "FileStatus",
    "check_files",
    "data_path",
    "data_root",
    "default_data_root",
    "fetch_files",
    "load_catalogue",
    "sha256_of",
]
