"""Keyframe scores of the parsing part, cached per video so that an interrupted run resumes.

Scoring every keyframe of the full sets takes hours on 2 CPU cores, so each video's
``score_modalities`` result is written (atomically) under
``cache_root()/scores/<code>/<model>/<set>/<video>.pkl`` as soon as it is computed, and read back
by a later run. The key is exact: ``<code>`` hashes the sources of ``jaxpose`` and ``kernels``
(any change to them scores afresh) and ``<model>`` the pickled :class:`AssemblyModel` (state
space, transitions, classifier, settings); the video folder is part of the set's cache,
which is a deterministic function of its name (``_videos.py``).
"""

from __future__ import annotations

import functools
import hashlib
import pickle
from pathlib import Path

from benchmarks.assembly._videos import cache_root
from jaxpose._io import atomic_write
from jaxpose.methods.assembly_parser import AssemblyModel, VideoScores, score_modalities

_SOURCES = Path(__file__).resolve().parents[2]


@functools.cache
def code_fingerprint() -> str:
    """12 hex digits of the SHA-256 of every ``.py`` file under ``jaxpose/`` and ``kernels/``,
    computed once per process (the code it imported, even if the files change later)."""
    digest = hashlib.sha256()
    for package in ("jaxpose", "kernels"):
        for path in sorted((_SOURCES / package).rglob("*.py")):
            digest.update(str(path.relative_to(_SOURCES)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def model_fingerprint(model: AssemblyModel) -> str:
    """12 hex digits of the SHA-256 of the pickled model."""
    return hashlib.sha256(pickle.dumps(model)).hexdigest()[:12]


def cached_keyframe_scores(model: AssemblyModel, folder) -> dict[str, VideoScores]:
    """``score_modalities(model, folder, frames="keyframes")``, read from the cache when there.

    ``folder`` is a video of a cached set (its parent folder names the set, e.g.
    ``child-n72-seed1``).
    """
    root = Path(folder.root)
    path = (cache_root() / "scores" / code_fingerprint() / model_fingerprint(model)
            / root.parent.name / f"{root.name}.pkl")  # fmt: skip
    if path.exists():
        with open(path, "rb") as f:
            return pickle.load(f)
    scores = score_modalities(model, folder, frames="keyframes")
    atomic_write(path, lambda f: pickle.dump(scores, f))
    return scores


code_fingerprint()  # at import, next to importing jaxpose
