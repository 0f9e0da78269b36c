"""Stored keyframe scores of the assembly parser, keyed so that they never freeze the code.

Scoring a keyframe registers every hypothesis state (``score_modalities``: minutes of CPU per
keyframe on the child's-play set), so scores are stored per video and read back. A stored file
is only as good as its key:

``scorer-v<SCORER_VERSION>/jax-<jax>_jaxlib-<jaxlib>_<backend>/<model digest>/<set>/<video>.npz``

* ``SCORER_VERSION`` (``jaxpose.methods.assembly``) is bumped on purpose in the commit
  that changes any score; editing other code (a solver used elsewhere, a docstring) keeps the
  stored scores valid;
* the environment tag names the jax and jaxlib versions and the backend, whose compilers decide
  the last bits of every float;
* the model digest (:func:`model_digest`) is a SHA-256 over the trained model's numeric arrays
  and settings in a canonical order, not over its pickle, so it does not depend on
  ``PYTHONHASHSEED``, dict order or the pickle protocol;
* the set and video are the folder's parent and own name (a benchmark's sets are deterministic
  functions of their names).

Files are ``.npz`` of plain arrays, written atomically and read with ``allow_pickle=False``:
no pickle is ever loaded. Because the version is bumped by hand, a change that alters scores
without a bump would be trusted; :func:`reproduce` catches that by re-scoring a sample of
stored (keyframe, state) pairs with the current code, within float32 tolerance:
log-likelihoods within a relative :data:`LOG_LIK_RTOL` and every pose coordinate within
:data:`POSE_ATOL` (px for the translations, rad for the angle, modulo the turns that map the
sub-part's template onto itself: :func:`jaxpose.assembly.boxes.rotational_symmetry`).
:func:`migrate` moves stored scores to their key only after that check passes on them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jaxlib
import numpy as np

from jaxpose._atomic import atomic_savez, atomic_write
from jaxpose.assembly.boxes import rotational_symmetry
from jaxpose.assembly.state import AssemblyState
from jaxpose.assembly.state_space import StateSpace
from jaxpose.io.block_video import BlockVideoFolder, read_block_video
from jaxpose.methods.assembly import (
    SCORER_VERSION,
    AssemblyModel,
    VideoScores,
    score_modalities,
)

__all__ = [
    "LOG_LIK_RTOL",
    "POSE_ATOL",
    "Migration",
    "Mismatch",
    "Reproduction",
    "ScoreKey",
    "environment_tag",
    "migrate",
    "model_digest",
    "read_scores",
    "reproduce",
    "scores_from_arrays",
    "scores_to_arrays",
    "write_scores",
]

#: Relative tolerance on a re-scored log-likelihood: float32 accumulation over an image of
#: eq. 2's per-pixel terms, well below the nats that separate two states.
LOG_LIK_RTOL = 1e-5
#: Absolute tolerance on a re-scored pose coordinate (``theta`` in rad, ``tx``, ``ty`` in px):
#: the registration's convergence tolerance, far below a pixel.
POSE_ATOL = 1e-3


def environment_tag() -> str:
    """``"jax-<version>_jaxlib-<version>_<backend>"`` of this process (part of the key)."""
    return f"jax-{jax.__version__}_jaxlib-{jaxlib.__version__}_{jax.default_backend()}"


# ----------------------------------------------------------------------------- model digest


def _feed(digest, value: Any) -> None:
    """Update ``digest`` with a typed, canonical encoding of ``value``: arrays by dtype, shape
    and bytes; containers in their order (dicts sorted by key); dataclasses, NamedTuples and
    equinox modules by their field names and values; assembly states by their canonical
    sub-part layouts. Nothing depends on ``hash()`` or on a pickle."""

    def tag(name: str, payload: bytes = b"") -> None:
        digest.update(f"<{name}:{len(payload)}>".encode())
        digest.update(payload)

    if value is None or isinstance(value, bool | int | float | str):
        tag(type(value).__name__, repr(value).encode())
    elif isinstance(value, np.generic):
        _feed(digest, value.item())
    elif isinstance(value, np.ndarray | jax.Array):
        array = np.ascontiguousarray(np.asarray(value))
        tag(f"array {array.dtype.str} {array.shape}", array.tobytes())
    elif isinstance(value, AssemblyState):
        tag("AssemblyState")
        _feed(digest, (value.library, value._parts))
    elif isinstance(value, StateSpace):
        tag("StateSpace")
        _feed(digest, (value.library, value.states))
    elif isinstance(value, tuple) and hasattr(value, "_fields"):  # NamedTuple
        tag(f"namedtuple {type(value).__name__}")
        _feed(digest, {name: getattr(value, name) for name in value._fields})
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):  # incl. eqx.Module
        tag(f"dataclass {type(value).__name__}")
        _feed(digest, {f.name: getattr(value, f.name) for f in dataclasses.fields(value)})
    elif isinstance(value, dict):
        tag(f"dict {len(value)}")
        for name in sorted(value):
            _feed(digest, name)
            _feed(digest, value[name])
    elif isinstance(value, list | tuple):
        tag(f"{type(value).__name__} {len(value)}")
        for item in value:
            _feed(digest, item)
    else:
        raise TypeError(f"model_digest: no canonical encoding for {type(value).__name__}")


def model_digest(model: AssemblyModel) -> str:
    """16 hex digits of the SHA-256 of the canonical encoding of ``model``: its state space
    (library and states), both transition models, the pixel classifier's arrays and the
    settings. Equal models give equal digests in any process."""
    if not isinstance(model, AssemblyModel):
        raise ValueError(f"model: expected an AssemblyModel, got {type(model).__name__}")
    digest = hashlib.sha256()
    _feed(digest, model)
    return digest.hexdigest()[:16]


# ----------------------------------------------------------------------------- key and files


@dataclasses.dataclass(frozen=True)
class ScoreKey:
    """Where the scores of one video by one model live, relative to a store's root.

    Attributes:
        scorer_version: ``SCORER_VERSION`` of the code that scored it.
        environment: :func:`environment_tag` of the process that scored it.
        model: :func:`model_digest` of the scoring model.
        set_name: the video's set (its folder's parent's name, e.g. ``child-n72-seed1``).
        video: the video folder's name, e.g. ``video_007``.
    """

    scorer_version: int
    environment: str
    model: str
    set_name: str
    video: str

    @classmethod
    def of(cls, model: AssemblyModel, video: Any) -> ScoreKey:
        """The key of ``video`` (a folder path or :class:`BlockVideoFolder`) scored by
        ``model`` with the current code in this process."""
        root = Path(video.root if isinstance(video, BlockVideoFolder) else video)
        return cls(
            SCORER_VERSION, environment_tag(), model_digest(model), root.parent.name, root.name
        )

    @property
    def path(self) -> Path:
        """``scorer-v<version>/<environment>/<model>/<set>/<video>.npz``."""
        return (
            Path(f"scorer-v{self.scorer_version}")
            / self.environment
            / self.model
            / self.set_name
            / f"{self.video}.npz"
        )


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
        rows = [
            poses[t * counts.shape[1] : (t + 1) * counts.shape[1]] for t in range(counts.shape[0])
        ]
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


def write_scores(path: str | os.PathLike, scores: dict[str, VideoScores]) -> Path:
    """Write ``scores`` to the ``.npz`` file ``path`` atomically (never half-written)."""
    return atomic_savez(path, scores_to_arrays(scores))


def read_scores(path: str | os.PathLike) -> dict[str, VideoScores]:
    """The scores stored at ``path`` (``allow_pickle=False``: an object array is an error)."""
    with np.load(path, allow_pickle=False) as arrays:
        return scores_from_arrays({name: arrays[name] for name in arrays.files})


# ----------------------------------------------------------------------------- reproduction


class Mismatch(NamedTuple):
    """One stored score that the current code does not reproduce.

    Attributes:
        modality: ``"rgb"``, ``"depth"`` or ``"combined"``.
        frame: the keyframe's frame number.
        state: the state's index in the scoring model's space.
        field: ``"log_lik"`` or ``"pose"``.
        stored: the stored value (for a pose, the coordinate that differs most).
        fresh: the re-scored value.
    """

    modality: str
    frame: int
    state: int
    field: str
    stored: float
    fresh: float


class Reproduction(NamedTuple):
    """The result of :func:`reproduce` on one video.

    Attributes:
        video: the video folder.
        pairs: number of (keyframe, state) pairs re-scored, each compared in every modality.
        mismatches: the scores outside the tolerances, in (frame, state, modality) order.
    """

    video: str
    pairs: int
    mismatches: tuple[Mismatch, ...]

    @property
    def passed(self) -> bool:
        return not self.mismatches


def _evenly(items: Sequence, count: int) -> list:
    """``count`` items spread evenly over ``items`` (all of them if fewer), first and last
    included: a deterministic sample."""
    if count >= len(items):
        return list(items)
    return [items[i] for i in np.linspace(0, len(items) - 1, count).round().astype(int)]


def _pose_mismatch(
    stored: np.ndarray, fresh: np.ndarray, orders: np.ndarray
) -> tuple[float, float] | None:
    """The (stored, fresh) coordinate that differs most if beyond :data:`POSE_ATOL` (NaN
    matches NaN only), else None. Sub-part ``c``'s angles are compared modulo
    ``2 pi / orders[c]``: a turn by a symmetry of its template registers the same template to
    the same pixels (eq. 7), so two runs may land on either of those equal minima."""
    stored, fresh = np.asarray(stored, np.float64), np.asarray(fresh, np.float64)
    if stored.shape != fresh.shape:
        return (math.nan, math.nan)
    nan = np.isnan(stored) | np.isnan(fresh)
    gap = np.abs(stored - fresh)
    if gap.size:
        period = 2 * np.pi / np.asarray(orders, np.float64)
        turn = fresh[:, 0] - stored[:, 0]
        gap[:, 0] = np.abs((turn + period / 2) % period - period / 2)
    gap = np.where(nan, np.where(np.isnan(stored) == np.isnan(fresh), 0.0, np.inf), gap)
    if gap.size == 0 or gap.max() <= POSE_ATOL:
        return None
    worst = np.unravel_index(np.argmax(gap), gap.shape)
    return float(stored[worst]), float(fresh[worst])


def _log_lik_matches(stored: float, fresh: float) -> bool:
    if math.isinf(stored) or math.isinf(fresh):
        return stored == fresh
    return abs(stored - fresh) <= LOG_LIK_RTOL * max(abs(stored), abs(fresh))


def reproduce(
    model: AssemblyModel,
    video: Any,
    stored: dict[str, VideoScores],
    *,
    keyframes: int = 2,
    states: int = 4,
) -> Reproduction:
    """Re-score a sample of ``stored``'s (keyframe, state) pairs with the current code and
    compare them within :data:`LOG_LIK_RTOL` and :data:`POSE_ATOL`.

    The sample: ``keyframes`` keyframes spread evenly over the video and, at each, ``states``
    of its scored states spread evenly over the space. Each keyframe is re-scored alone with a
    model restricted to its sampled states (``reachable_only=False``): a state's eq. 2 score and
    registration depend only on that state and the frame, not on the rest of the space.

    Args:
        model: the model that produced ``stored`` (same digest).
        video: its video folder (path or :class:`BlockVideoFolder`).
        stored: ``{modality: VideoScores}`` at the video's keyframes, as read back.
        keyframes, states: sample sizes (>= 1).

    Returns:
        A :class:`Reproduction`; ``passed`` when every compared score is within tolerance.
    """
    if not isinstance(keyframes, int) or not isinstance(states, int) or min(keyframes, states) < 1:
        raise ValueError(f"keyframes, states: expected ints >= 1, got {keyframes!r}, {states!r}")
    folder = video if isinstance(video, BlockVideoFolder) else read_block_video(video)
    first = next(iter(stored.values()))
    modalities = tuple(stored)
    pairs, mismatches = 0, []
    hypotheses = model.hypotheses()  # per state, its sub-parts' boxes in pose order
    for t in _evenly(range(len(first.frames)), keyframes):
        frame = int(first.frames[t])
        chosen = _evenly(np.flatnonzero(first.scored[t]).tolist(), states)
        space = StateSpace([model.space.states[s] for s in chosen], model.space.library)
        restricted = dataclasses.replace(model, space=space)
        view = dataclasses.replace(folder, keyframes=(frame,))
        fresh = score_modalities(
            restricted, view, modalities, frames="keyframes", reachable_only=False
        )
        pairs += len(chosen)
        for s in chosen:
            i = space.index(model.space.states[s])
            for modality in modalities:
                old, new = stored[modality], fresh[modality]
                a, b = float(old.log_lik[t, s]), float(new.log_lik[0, i])
                if not _log_lik_matches(a, b):
                    mismatches.append(Mismatch(modality, frame, s, "log_lik", a, b))
                orders = [rotational_symmetry(boxes) for boxes in hypotheses[s]]
                pose = _pose_mismatch(old.poses[t][s], new.poses[0][i], orders)
                if pose is not None:
                    mismatches.append(Mismatch(modality, frame, s, "pose", *pose))
    return Reproduction(str(folder.root), pairs, tuple(mismatches))


# ----------------------------------------------------------------------------- migration


class Migration(NamedTuple):
    """The result of :func:`migrate`.

    Attributes:
        checked: the :class:`Reproduction` of each sampled video.
        moved: the files written under the new key (empty when the check failed).
    """

    checked: tuple[Reproduction, ...]
    moved: tuple[Path, ...]

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.checked)


def migrate(
    entries: Sequence[tuple[Path, AssemblyModel, BlockVideoFolder]],
    into: str | os.PathLike,
    *,
    videos_per_set: int = 2,
    keyframes: int = 2,
    states: int = 4,
    progress=None,
) -> Migration:
    """Move stored score files of another key to the current key under ``into``, only if the
    current code reproduces them (:func:`reproduce` on a sample); else move nothing.

    Args:
        entries: ``(file, model, folder)``: each stored file, the model that scored it and its
            video folder.
        into: the store root of the current keys (:attr:`ScoreKey.path`).
        videos_per_set: videos re-scored per set (spread evenly over the set's entries).
        keyframes, states: the sample of each video (:func:`reproduce`).
        progress: optional ``callable(Reproduction)`` called after each checked video.

    Returns:
        A :class:`Migration`. When every sampled video passes, each file is copied byte for
        byte (atomically) to ``into / ScoreKey.of(model, folder).path`` and then removed from
        its old place; an entry already under its new key is left as it is.
    """
    by_set: dict[str, list] = {}
    for entry in entries:
        by_set.setdefault(Path(entry[2].root).parent.name, []).append(entry)
    checked = []
    for name in sorted(by_set):
        for path, model, folder in _evenly(
            sorted(by_set[name], key=lambda e: str(e[0])), videos_per_set
        ):
            result = reproduce(model, folder, read_scores(path), keyframes=keyframes, states=states)
            checked.append(result)
            if progress is not None:
                progress(result)
    if not all(r.passed for r in checked):
        return Migration(tuple(checked), ())
    into, moved = Path(into), []
    for path, model, folder in entries:
        target = into / ScoreKey.of(model, folder).path
        if Path(path).resolve() == target.resolve():
            continue
        read_scores(path)  # a plain-array file, or an error before anything moves
        data = Path(path).read_bytes()
        moved.append(atomic_write(target, lambda f, data=data: f.write(data)))
    for path, model, folder in entries:
        if Path(path).resolve() != (into / ScoreKey.of(model, folder).path).resolve():
            Path(path).unlink()
    return Migration(tuple(checked), tuple(moved))
