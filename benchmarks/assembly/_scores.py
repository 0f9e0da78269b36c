"""Keyframe scores of the parsing part, cached per video so that an interrupted run resumes.

Scoring every keyframe of the full sets takes hours on 2 CPU cores, so each video's
``score_modalities`` result is written (atomically) under
``cache_root()/scores/<code>/<model>/<set>/<video>.pkl`` as soon as it is computed, and read back
by a later run. The key is exact: ``<code>`` hashes the code of the scorer,
:mod:`jaxpose.methods.assembly_parser` and every ``jaxpose`` module it imports, transitively,
as syntax trees without docstrings (any change to the code scores afresh; an edit to the
documentation, or to a module elsewhere, e.g. the metrics or the body models, keeps the scores
of hours of registration), and ``<model>`` the pickled
:class:`AssemblyModel` (state space, transitions, classifier, settings); the video folder is
part of the set's cache, which is a deterministic function of its name (``_videos.py``).
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
import pickle
from pathlib import Path

from benchmarks.assembly._videos import cache_root
from jaxpose._io import atomic_write
from jaxpose.methods.assembly_parser import AssemblyModel, VideoScores, score_modalities

_SOURCES = Path(__file__).resolve().parents[2]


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
