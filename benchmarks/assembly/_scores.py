"""Keyframe scores of the parsing part, stored per video so that an interrupted run resumes.

Scoring every keyframe of the full sets takes many core-hours, longer than one working session
on this project's machines, whose home folders do not outlive the session. So each video's
``score_modalities`` result is written (atomically, as a ``.npz`` of plain arrays: no pickle is
ever loaded) under its key ``scorer-v<N>/<jax, jaxlib, backend>/<model digest>/<set>/<video>.npz``
(:class:`jaxpose.methods.assembly.store.ScoreKey`) as soon as it is computed, and read back by a
later run from either of two roots:

* the score archive :data:`ARCHIVE` (``benchmarks/assembly/score_archive``, part of the
  repository): scores that a run measured and that were committed with
  ``python -m benchmarks.assembly._scores archive``;
* the user cache ``cache_root()/scores`` (``$JAXPOSE_CACHE``), where new scores are written.

``python -m benchmarks.assembly._scores migrate --from DIR`` moves the files of an older key
(``DIR/<model>/<set>/<video>.npz``, the layout of the source-hashing key it replaces) to the
current key, only after ``assembly_store.reproduce`` passes on a sample of them; otherwise it
exits 1 and moves nothing.
"""

from __future__ import annotations

from pathlib import Path

from benchmarks.assembly._videos import cache_root
from jaxpose.io.block_video import read_block_video
from jaxpose.methods.assembly import AssemblyModel, VideoScores, score_modalities
from jaxpose.methods.assembly.store import (
    ScoreKey,
    environment_tag,
    read_scores,
    scores_to_arrays,
    write_scores,
)

_SOURCES = Path(__file__).resolve().parents[2]
#: The committed score archive (module docstring): searched before the user cache.
ARCHIVE = Path(__file__).resolve().parent / "score_archive"


def cache() -> Path:
    """The user cache of scores, ``cache_root()/scores``: where new scores are written."""
    return cache_root() / "scores"


def stored(model: AssemblyModel, folder) -> Path | None:
    """The archive's or else the cache's file of ``folder``'s scores by ``model``, if any."""
    entry = ScoreKey.of(model, folder).path
    return next((root / entry for root in (ARCHIVE, cache()) if (root / entry).exists()), None)


def cached_keyframe_scores(model: AssemblyModel, folder) -> dict[str, VideoScores]:
    """``score_modalities(model, folder, frames="keyframes")``, read from the archive or the
    cache when there, else computed and written to the cache.

    ``folder`` is a video of a cached set (its parent folder names the set, e.g.
    ``child-n72-seed1``).
    """
    path = stored(model, folder)
    if path is not None:
        return read_scores(path)
    scores = score_modalities(model, folder, frames="keyframes")
    write_scores(cache() / ScoreKey.of(model, folder).path, scores)
    return scores


def score_video_arrays(model: AssemblyModel, root: str) -> tuple[str, dict]:
    """The keyframe scores of the video folder ``root`` as plain arrays, with the
    :func:`~jaxpose.methods.assembly.store.environment_tag` of the process that computed them:
    the task that a ``--fill`` worker runs (the client writes them under the worker's
    environment, so workers need no shared cache)."""
    scores = score_modalities(model, read_block_video(root), frames="keyframes")
    return environment_tag(), scores_to_arrays(scores)


def archive(source: Path | None = None, into: Path = ARCHIVE) -> list[Path]:
    """Copy the cached scores (``source``, default the user cache) that the archive ``into``
    lacks into it, each file written atomically. Returns the archive files added."""
    from jaxpose._atomic import atomic_write

    source = cache() if source is None else source
    added = []
    for path in sorted(source.rglob("scorer-v*/*/*/*/*.npz")):
        target = into / path.relative_to(source)
        if not target.exists():
            read_scores(path)  # plain arrays only
            data = path.read_bytes()
            added.append(atomic_write(target, lambda f, data=data: f.write(data)))
    return added


def _old_entries(old: Path, quick: bool):
    """``(file, model, folder)`` of each file of an archive of the old layout
    ``<model>/<set>/<video>.npz``: the set's kind names the model that scored it (Table 1's
    for controlled sets, the full child model for child sets; ``parsing.py``)."""
    from benchmarks.assembly import parsing

    setup = parsing.prepare(parsing.size_of(quick), parallax=True)
    entries = []
    for path in sorted(old.glob("*/*/*.npz")):
        set_name = path.parent.name
        model = setup.table1_model if set_name.startswith("controlled") else setup.full
        folder = read_block_video(cache_root() / set_name / path.stem)
        entries.append((path, model, folder))
    return entries


def main(argv: list[str] | None = None) -> int:
    import argparse

    from jaxpose.methods.assembly.store import LOG_LIK_RTOL, POSE_ATOL, migrate

    cli = argparse.ArgumentParser(
        prog="python -m benchmarks.assembly._scores",
        description="The parsing benchmark's per-video score store.",
    )
    commands = cli.add_subparsers(dest="command", required=True)
    commands.add_parser("archive", help=f"copy the cached scores into {ARCHIVE}")
    move = commands.add_parser(
        "migrate",
        help="move an old-key archive to the current key, after a reproduction check on a sample",
    )
    move.add_argument(
        "--from",
        dest="source",
        type=Path,
        required=True,
        help="the old archive, e.g. benchmarks/assembly/score_archive/6448b5f9cbff",
    )
    move.add_argument("--into", type=Path, default=ARCHIVE)
    move.add_argument("--sample", type=int, default=2, help="videos re-scored per set")
    move.add_argument("--keyframes", type=int, default=2, help="keyframes re-scored per video")
    move.add_argument("--states", type=int, default=4, help="states re-scored per keyframe")
    move.add_argument("--sets", nargs="+", help="only the old entries of these sets")
    move.add_argument("--quick", action="store_true", help="the --quick models and sets")
    options = cli.parse_args(argv)
    if options.command == "archive":
        for path in archive():
            print(path.relative_to(_SOURCES))
        return 0
    entries = _old_entries(options.source, options.quick)
    if options.sets:
        entries = [e for e in entries if e[0].parent.name in options.sets]

    def report(result) -> None:
        worst = {}
        for m in result.mismatches:
            gap = abs(m.stored - m.fresh)
            worst[m.field] = max(worst.get(m.field, 0.0), gap)
        verdict = "ok" if result.passed else f"{len(result.mismatches)} mismatches {worst}"
        print(
            f"check {Path(result.video).parent.name}/{Path(result.video).name}: "
            f"{result.pairs} pairs, {verdict}",
            flush=True,
        )

    print(
        f"migrate: {len(entries)} files; tolerance log_lik rtol {LOG_LIK_RTOL}, "
        f"pose atol {POSE_ATOL}",
        flush=True,
    )
    result = migrate(
        entries,
        options.into,
        videos_per_set=options.sample,
        keyframes=options.keyframes,
        states=options.states,
        progress=report,
    )
    failed = sum(not r.passed for r in result.checked)
    if not result.passed:
        print(
            f"migrate: refused, {failed} of {len(result.checked)} sampled videos do not "
            f"reproduce; nothing moved"
        )
        return 1
    print(
        f"migrate: {len(result.checked)} sampled videos reproduce; "
        f"{len(result.moved)} files moved to {options.into}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
