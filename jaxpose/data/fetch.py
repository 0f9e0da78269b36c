"""Download catalogued files from their public sources into a data root.

Each file is streamed into ``<name>.part`` beside its target, its sha256 checked against the
catalogue, and only then renamed onto the target (``os.replace``, atomic on one file system):
the target is either absent or complete and verified. An interrupted download keeps its
``.part``, and the next run asks only for the missing tail (HTTP ``Range: bytes=N-``), hashing
the bytes it already has first; a server that ignores the range sends the whole file, which
replaces the part. A file whose bytes do not match is deleted, ``.part`` included, and reported
with both checksums. Files already present with the right checksum are skipped.
"""

from __future__ import annotations

import hashlib
import os
import urllib.error
import urllib.request
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from jaxpose import __version__
from jaxpose.data.catalogue import DEFAULT_MIRROR, CatalogueFile, sha256_of

__all__ = ["FetchError", "FetchSummary", "fetch_files"]

_CHUNK = 1 << 16
_TIMEOUT_S = 60.0


class FetchError(OSError):
    """A file could not be fetched; the message is one line naming the file or its URL."""


@dataclass(frozen=True)
class FetchSummary:
    """What :func:`fetch_files` did: data-root-relative paths fetched and skipped, bytes read."""

    fetched: tuple[str, ...]
    skipped: tuple[str, ...]
    downloaded_bytes: int


def _open(url: str, offset: int):
    """The HTTP response for ``url`` from byte ``offset`` on (a plain GET when ``offset`` is 0)."""
    headers = {"User-Agent": f"jaxpose/{__version__}"}
    if offset:
        headers["Range"] = f"bytes={offset}-"
    try:
        return urllib.request.urlopen(urllib.request.Request(url, headers=headers),
                                      timeout=_TIMEOUT_S)  # fmt: skip
    except urllib.error.HTTPError as err:
        if err.code == 416 and offset:  # the part is longer than the file: start again
            return None
        raise FetchError(f"{url}: HTTP {err.code} {err.reason}") from None
    except (urllib.error.URLError, OSError) as err:
        reason = getattr(err, "reason", err)
        raise FetchError(f"{url}: {reason} (rerun to resume)") from None


def _download(url: str, part: Path, progress: Callable[[int], None]) -> str:
    """Stream ``url`` into ``part``, resuming what it holds; the hex sha256 of the whole part."""
    offset = part.stat().st_size if part.exists() else 0
    response = _open(url, offset)
    if response is None:
        part.unlink()
        offset, response = 0, _open(url, 0)
    with response:
        resumed = offset and response.status == 206
        content_range = response.headers.get("Content-Range", "")
        if resumed and not content_range.startswith(f"bytes {offset}-"):
            raise FetchError(f"{url}: asked for bytes {offset}- but got {content_range!r}")
        if resumed:
            with open(part, "rb") as f:
                digest = hashlib.file_digest(f, "sha256")
        else:
            digest = hashlib.sha256()
        with open(part, "ab" if resumed else "wb") as f:
            try:
                while chunk := response.read(_CHUNK):
                    f.write(chunk)
                    digest.update(chunk)
                    progress(len(chunk))
            except OSError as err:
                raise FetchError(f"{url}: {err} (rerun to resume)") from None
            f.flush()
            os.fsync(f.fileno())
    return digest.hexdigest()


def _fetch_one(file: CatalogueFile, dest: Path, mirror: str, progress) -> None:
    target = dest / file.path
    part = target.with_name(target.name + ".part")
    created = [p for p in reversed(target.parents) if not p.exists()]
    target.parent.mkdir(parents=True, exist_ok=True)
    url = file.url(mirror)
    try:
        resumed = part.exists()
        if resumed and part.stat().st_size == file.size and sha256_of(part) == file.sha256:
            actual = file.sha256  # complete but not yet renamed: nothing to ask for
        else:
            actual = _download(url, part, progress)
        if actual != file.sha256 and resumed:  # the old part may be what was wrong: once more
            part.unlink()
            actual = _download(url, part, progress)
        if actual != file.sha256:
            part.unlink()
            raise FetchError(f"{file.path}: sha256 mismatch, expected {file.sha256}, got "
                             f"{actual} (from {url}); nothing was written")  # fmt: skip
        os.replace(part, target)
    except BaseException:
        for folder in reversed(created):  # folders made for this file only, if still empty
            if folder.is_dir() and not any(folder.iterdir()):
                folder.rmdir()
        raise


def fetch_files(
    files: Sequence[CatalogueFile],
    dest: str | Path,
    *,
    mirror: str = DEFAULT_MIRROR,
    progress: Callable[[int, int], None] | None = None,
) -> FetchSummary:
    """Fetch every file of ``files`` that ``dest`` lacks or holds with the wrong checksum.

    Args:
        files: catalogue entries (e.g. ``load_catalogue().select("cmu")``).
        dest: the data root to fill (created if missing).
        mirror: base URL laid out as ``{mirror}/{repo}/{commit}/{source_path}``.
        progress: ``progress(done, total)`` in bytes, called as bytes arrive.

    Raises:
        FetchError: on the first file that cannot be fetched (HTTP error with its URL, network
            failure, checksum mismatch with both sums); files fetched before it stay in place.
    """
    dest = Path(dest).expanduser()
    todo, skipped = [], []
    for file in files:
        target = dest / file.path
        if target.is_file() and sha256_of(target) == file.sha256:
            skipped.append(file.path)
        else:
            todo.append(file)
    total = sum(file.size for file in todo)
    done = 0

    def advance(n: int) -> None:
        nonlocal done
        done += n
        if progress is not None:
            progress(done, max(total, done))

    for file in todo:
        _fetch_one(file, dest, mirror, advance)
    return FetchSummary(tuple(f.path for f in todo), tuple(skipped), done)
