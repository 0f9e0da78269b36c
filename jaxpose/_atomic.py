"""Atomic file writes: nothing on disk is ever half-written (DESIGN.md, "Bad input").

The one implementation of atomic files and folders, used by every layer that writes (the
pixel classifier and limb priors below ``jaxpose.io``, the folder formats of ``jaxpose.io``,
the parser's model folders, the CLI's and the benchmarks' JSON), so it sits at the bottom of
the layers beside ``jaxpose._checks``.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

import numpy as np

__all__ = ["atomic_write", "atomic_savez", "write_json_atomic", "check_new_folder", "staged_folder"]


def atomic_write(path: str | os.PathLike, write: Callable[[BinaryIO], object]) -> Path:
    """Call ``write(file)`` on a temporary sibling of ``path``, then rename it over ``path``
    (readable by all: 0644); on any failure the temporary file is removed and ``path`` is
    untouched. Returns ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.chmod(tmp, 0o644)  # mkstemp creates 0600
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    return path


def atomic_savez(
    path: str | os.PathLike, arrays: dict[str, np.ndarray], *, compressed: bool = True
) -> Path:
    """:func:`atomic_write` of ``arrays`` as the ``.npz`` file ``path``."""
    save = np.savez_compressed if compressed else np.savez
    return atomic_write(path, lambda f: save(f, **arrays))


def write_json_atomic(
    path: str | os.PathLike,
    payload: object,
    *,
    indent: int = 2,
    sort_keys: bool = False,
    allow_nan: bool = True,
) -> Path:
    """:func:`atomic_write` of ``payload`` as JSON text (``json.dumps`` with these options, then
    a newline) to ``path``; a payload that does not serialise leaves ``path`` untouched."""
    text = json.dumps(payload, indent=indent, sort_keys=sort_keys, allow_nan=allow_nan) + "\n"
    return atomic_write(path, lambda f: f.write(text.encode()))


def check_new_folder(name: str, out: str | os.PathLike) -> Path:
    """``out`` as a Path; ``ValueError`` naming ``name`` unless it is absent or an empty folder."""
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ValueError(f"{name}: {out} already exists and is not an empty folder")
    return out


@contextmanager
def staged_folder(out: str | os.PathLike, name: str = "out") -> Iterator[Path]:
    """Build a folder atomically: yields a temporary sibling of ``out`` to fill, renamed to
    ``out`` (readable by all: 0755) when the block succeeds and removed when it raises, so no
    half-written folder is ever left. ``out`` must be absent or an empty folder."""
    out = check_new_folder(name, out)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        yield staging
        os.chmod(staging, 0o755)
        if out.exists():
            out.rmdir()
        staging.rename(out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
