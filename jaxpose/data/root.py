"""The data root (DESIGN.md, "Contracts": data root).

Real third-party data (motion capture, multi-view images) is read from the folder named by the
``JAXPOSE_DATA`` environment variable, or by default from ``../shared/data`` next to the
repository root. Nothing under it is ever copied into the repository; only artefacts derived by
the project's own scripts (e.g. fitted prior parameters) are shipped. ``jaxpose data fetch``
fills it from the files' public sources.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["data_root", "data_path", "default_data_root"]

_REPO_ROOT = Path(__file__).resolve().parents[2]


def _candidates() -> list[Path]:
    """``$JAXPOSE_DATA`` alone when it is set (an explicit choice is never second-guessed),
    else ``<repository>/../shared/data`` and ``<working directory>/../shared/data``."""
    env = os.environ.get("JAXPOSE_DATA")
    if env:
        return [Path(env).expanduser()]
    beside_repository = _REPO_ROOT.parent / "shared" / "data"
    beside_cwd = Path.cwd().parent / "shared" / "data"
    return [beside_repository] + ([beside_cwd] if beside_cwd != beside_repository else [])


def default_data_root() -> Path:
    """Where the data root is expected, whether or not it exists yet: ``$JAXPOSE_DATA`` if set,
    else ``<repository>/../shared/data`` (``jaxpose data fetch`` fills it by default)."""
    return _candidates()[0]


def data_root() -> Path:
    """The data root: ``$JAXPOSE_DATA`` if set, else ``<repository>/../shared/data``.

    Raises:
        FileNotFoundError: if the folder does not exist; the message says where it looked and
            how to get the data.
    """
    candidates = _candidates()
    for candidate in candidates:
        if candidate.is_dir():
            return candidate.resolve()
    looked = ", ".join(str(c) for c in candidates)
    raise FileNotFoundError(
        f"jaxpose data root not found (looked in {looked}); run `jaxpose data fetch` or set "
        "JAXPOSE_DATA to the folder that holds cmu_mocap/ and middlebury_mview/"
    )


def data_path(*parts: str) -> Path:
    """A file or folder under the data root; ``FileNotFoundError`` naming it if it is missing."""
    path = data_root().joinpath(*parts)
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist under the jaxpose data root")
    return path
