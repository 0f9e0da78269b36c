"""Keyframe scores of the parsing part, stored per video so that an interrupted run resumes.

Scoring every keyframe of the full sets takes hours on 2 CPU cores (Table 2: about 12 hours),
longer than one working session on this project's machines, whose home folders do not outlive
the session. So each video's ``score_modalities`` result is written (atomically, as a ``.npz``
of plain arrays: no pickle is ever loaded) under ``<root>/<code>/<model>/<set>/<video>.npz`` as
soon as it is computed, and read back by a later run from either of two roots:

* the score archive :data:`ARCHIVE` (``benchmarks/assembly/score_archive``, part of the
  repository): scores that a run measured and that were committed with
  ``python -m benchmarks.assembly._scores archive``, so that the full tables can be assembled
  over several sessions from the same code;
* the user cache ``cache_root()/scores`` (``$JAXPOSE_CACHE``), where new scores are written.

The key is exact: ``<code>`` hashes the code of the scorer,
:mod:`jaxpose.methods.assembly_parser` and every ``jaxpose`` module it imports, transitively,
as syntax trees without docstrings (any change to the code scores afresh; an edit to the
documentation, or to a module elsewhere, e.g. the metrics or the body models, keeps the scores
of hours of registration), and ``<model>`` the pickled
:class:`AssemblyModel` (state space, transitions, classifier, settings); the video folder is
part of the set's cache, which is a deterministic function of its name (``_videos.py``).
"""

from __future__ import annotations

import ast
import contextlib
import functools
import hashlib
import importlib.util
import os
import pickle
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from benchmarks.assembly._videos import cache_root
from jaxpose._io import atomic_savez, atomic_write
from jaxpose.methods.assembly_parser import AssemblyModel, VideoScores, score_modalities

_SOURCES = Path(__file__).resolve().parents[2]
#: The committed score archive (module docstring): searched before the user cache.
ARCHIVE = Path(__file__).resolve().parent / "score_archive"


def _with_parents(name: str) -> list[str]:
    """``name`` and the packages above it (importing a module runs their ``__init__``)."""
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


def _imported_names(tree: ast.Module) -> set[str]:
    """The ``jaxpose`` names of every import statement in ``tree`` (at any depth: imports inside
    functions count), with the parent packages that importing them runs."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            # ``from package import submodule`` imports the submodule too
            found = [node.module, *(f"{node.module}.{alias.name}" for alias in node.names)]
        else:
            continue
        for name in found:
            if name.split(".")[0] == "jaxpose":
                names.update(_with_parents(name))
    return names


def scorer_sources(root: str = "jaxpose.methods.assembly_parser") -> list[Path]:
    """The source files of ``root`` and of every ``jaxpose`` module it imports, transitively
    (read from the import statements, so modules imported lazily are included), sorted."""
    files, todo, seen = set(), _with_parents(root), set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        try:
            spec = importlib.util.find_spec(name)
        except ModuleNotFoundError:  # ``from module import function``: not a module
            continue
        if spec is None or not (spec.origin or "").endswith(".py"):
            continue
        path = Path(spec.origin).resolve()
        files.add(path)
        todo.extend(_imported_names(ast.parse(path.read_bytes())))
    return sorted(files)


def _code_only(source: bytes) -> str:
    """The syntax tree of a module without its docstrings (comments are not in the tree), so
    that edits to the documentation keep the key."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (
            isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
            and body
            and isinstance(body[0], ast.Expr)
            and isinstance(body[0].value, ast.Constant)
            and isinstance(body[0].value.value, str)
        ):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree)


@functools.cache
def code_fingerprint() -> str:
    """12 hex digits of the SHA-256 of the scorer's code (:func:`scorer_sources`, each with its
    path under the repository and its syntax tree without docstrings), computed once per
    process (the code it imported, even if the files change later)."""
    digest = hashlib.sha256()
    for path in scorer_sources():
        digest.update(str(path.relative_to(_SOURCES)).encode())
        digest.update(_code_only(path.read_bytes()).encode())
    return digest.hexdigest()[:12]


def model_fingerprint(model: AssemblyModel) -> str:
    """12 hex digits of the SHA-256 of the pickled model."""
    return hashlib.sha256(pickle.dumps(model)).hexdigest()[:12]


def scores_to_arrays(scores: dict[str, VideoScores]) -> dict[str, np.ndarray]:
    """``{modality: VideoScores}`` as flat named arrays (``"<modality>.<field>"``), for
    ``np.savez``: the poses of every (frame, state) concatenated into one ``(N, 3)`` float64
    array with their ``(T, S)`` sub-part counts, the timings as names and seconds."""
    arrays = {}
    for modality, s in scores.items():
        flat = [pose for row in s.poses for pose in row]
        arrays |= {
            f"{modality}.frames": np.asarray(s.frames),
            f"{modality}.granularity": np.asarray(s.granularity),
            f"{modality}.log_lik": np.asarray(s.log_lik),
            f"{modality}.scored": np.asarray(s.scored),
            f"{modality}.pose_counts": np.asarray([len(p) for p in flat], np.int64).reshape(
                s.log_lik.shape
            ),
            f"{modality}.poses": np.concatenate(
                [np.asarray(p, np.float64).reshape(-1, 3) for p in flat] or [np.zeros((0, 3))]
            ),
            f"{modality}.timing_names": np.asarray(list(s.timings), dtype=str),
            f"{modality}.timing_seconds": np.asarray(list(s.timings.values()), np.float64),
        }
    return arrays


def scores_from_arrays(arrays) -> dict[str, VideoScores]:
    """The inverse of :func:`scores_to_arrays` (poses come back as float64)."""
    fields: dict[str, dict[str, np.ndarray]] = {}
    for name in arrays:
        modality, field = name.split(".", 1)
        fields.setdefault(modality, {})[field] = arrays[name]
    out = {}
    for modality, get in fields.items():
        counts = get["pose_counts"]
        poses = np.split(get["poses"], np.cumsum(counts.reshape(-1))[:-1])
        rows = [poses[t * counts.shape[1] : (t + 1) * counts.shape[1]]
                for t in range(counts.shape[0])]  # fmt: skip
        out[modality] = VideoScores(
            frames=get["frames"],
            granularity=str(get["granularity"]),
            modality=modality,
            log_lik=get["log_lik"],
            scored=get["scored"],
            poses=rows,
            timings=dict(
                zip(get["timing_names"].tolist(), get["timing_seconds"].tolist(), strict=True)
            ),
        )
    return out


def _cache() -> Path:
    """The user cache of scores, ``cache_root()/scores``: where new scores are written."""
    return cache_root() / "scores"


def _entry(model: AssemblyModel, folder) -> Path:
    """``<code>/<model>/<set>/<video>.npz`` of ``folder`` scored by ``model``."""
    root = Path(folder.root)
    return (Path(code_fingerprint()) / model_fingerprint(model) / root.parent.name
            / f"{root.name}.npz")  # fmt: skip


def cached_keyframe_scores(model: AssemblyModel, folder) -> dict[str, VideoScores]:
    """``score_modalities(model, folder, frames="keyframes")``, read from the archive or the
    cache when there, else computed and written to the cache.

    ``folder`` is a video of a cached set (its parent folder names the set, e.g.
    ``child-n72-seed1``).
    """
    stored = _stored(model, folder)
    if stored is not None:
        with np.load(stored, allow_pickle=False) as arrays:
            return scores_from_arrays(arrays)
    scores = score_modalities(model, folder, frames="keyframes")
    atomic_savez(_cache() / _entry(model, folder), scores_to_arrays(scores))
    return scores


def _stored(model: AssemblyModel, folder) -> Path | None:
    """The archive's or else the cache's file of ``folder``'s scores by ``model``, if any."""
    entry = _entry(model, folder)
    return next((root / entry for root in (ARCHIVE, _cache()) if (root / entry).exists()), None)


def is_cached(model: AssemblyModel, folder) -> bool:
    """Whether :func:`cached_keyframe_scores` would load ``folder``'s scores, not compute them."""
    return _stored(model, folder) is not None


def process_identity(pid: int) -> str | None:
    """``"<pid> <boot id> <start time>"`` of the running process ``pid``, ``None`` if none runs.

    A pid alone does not name a process for long: a worker killed when a session ends leaves
    its pid free, and on a machine that is kept, an unrelated later process may get it. The
    boot id (``/proc/sys/kernel/random/boot_id``) and the process's start time (clock ticks
    since boot, field 22 of ``/proc/<pid>/stat``) tell them apart. Without procfs (not Linux)
    the identity is the pid alone.
    """
    proc = Path("/proc")
    if not (proc / "self" / "stat").exists():
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return None
        except PermissionError:  # another user's process: it runs
            pass
        return str(pid)
    try:
        stat = (proc / str(pid) / "stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    boot = (proc / "sys" / "kernel" / "random" / "boot_id").read_text().strip()
    start = stat.rsplit(")", 1)[1].split()[19]  # after "pid (comm)", field 3 is index 0
    return f"{pid} {boot} {start}"


def _holder_runs(claim: Path) -> bool:
    """Whether the process that wrote ``claim`` still runs (the same pid, boot and start time:
    :func:`process_identity`); a claim not yet written, or unreadable, counts as held: its
    worker has just created it."""
    try:
        holder = claim.read_text()
        pid = int(holder.split()[0])
    except (OSError, ValueError, IndexError):
        return True
    return process_identity(pid) == holder


@contextlib.contextmanager
def claim(model: AssemblyModel, folder) -> Iterator[bool]:
    """Claim the scoring of ``folder`` by ``model`` for this process, for the duration of the
    ``with`` block; yields whether the claim is this process's.

    The claim is a file ``<video>.claim`` beside the cache entry, created exclusively
    (``O_EXCL``) and holding the process's :func:`process_identity`, removed when the block
    ends; a claim left by a process that no longer runs (a killed worker, even when its pid
    has since been given to another process) is taken over. Workers that skip the videos they
    cannot claim share the sets without scoring a video twice (at worst, twice: two workers
    taking over the same stale claim at once; the cache entry is written atomically either way).
    """
    path = _cache() / _entry(model, folder).with_suffix(".claim")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists() and not _holder_runs(path):
        path.unlink(missing_ok=True)  # left by a killed worker
    try:
        descriptor = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        yield False
        return
    with os.fdopen(descriptor, "w") as file:
        file.write(process_identity(os.getpid()))
    try:
        yield True
    finally:
        path.unlink(missing_ok=True)


def archive(cache: Path | None = None, into: Path = ARCHIVE) -> list[Path]:
    """Copy the cached scores of the current code (``cache``, default the user cache) into the
    archive ``into`` (each file written atomically), and remove the archive's entries of any
    other code (they can no longer be read: the key is exact). Returns the archive files added."""
    cache = _cache() if cache is None else cache
    code = code_fingerprint()
    added = []
    for source in sorted((cache / code).rglob("*.npz")):
        target = into / source.relative_to(cache)
        if not target.exists():
            data = source.read_bytes()
            added.append(atomic_write(target, lambda f, data=data: f.write(data)))
    for stale in into.glob("*"):
        if stale.is_dir() and stale.name != code:
            shutil.rmtree(stale)
    return added


code_fingerprint()  # at import, next to importing jaxpose

if __name__ == "__main__":
    import argparse

    cli = argparse.ArgumentParser(description="The parsing benchmark's per-video score store.")
    cli.add_argument(
        "command", choices=["archive"], help=f"copy the current code's cached scores into {ARCHIVE}"
    )
    cli.parse_args()
    for path in archive():
        print(path.relative_to(_SOURCES))
