"""Test-world video sets of the assembly suite, written once and reused from a cache folder.

A set is ``jaxpose.synth.blocks.write_block_videos(kind, n_videos, seed)`` (the folder format of
``jaxpose synth blocks``); it is a deterministic function of its arguments, so the suite keeps it
under ``$JAXPOSE_CACHE/benchmarks/assembly/`` (default ``~/.cache/jaxpose``) and writes it only
when it is missing. Writing is staged (a temporary sibling renamed at the end), so an
interrupted run leaves no half-written set behind.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from tqdm import tqdm

from jaxpose.io.block_video import read_block_video
from jaxpose.synth import block_scripts as scripts
from jaxpose.synth import blocks


def cache_root() -> Path:
    """``$JAXPOSE_CACHE/benchmarks/assembly`` (default ``~/.cache/jaxpose/...``)."""
    base = os.environ.get("JAXPOSE_CACHE") or Path.home() / ".cache" / "jaxpose"
    return Path(base) / "benchmarks" / "assembly"


def video_set(kind: str, n_videos: int, seed: int, *, quick: bool = False) -> list[Path]:
    """The folders of the video set ``(kind, n_videos, seed)``, written first if missing.

    ``quick`` films every state for a shorter time (the same scripts of actions, fewer frames),
    so that ``--quick`` writes its sets in about a minute.
    """
    preset = scripts.CONTROLLED if kind == "controlled" else scripts.CHILD
    config = None
    name = f"{kind}-n{n_videos}-seed{seed}"
    if quick:
        reach = 2
        config = dataclasses.replace(
            preset, hold_frames=(2 * reach + 2, 2 * reach + 3), reach_frames=reach
        )
        name += "-quick"
    out = cache_root() / name
    if not (out / "index.json").exists():
        with tqdm(total=n_videos, desc=f"write {name}", unit="video") as bar:
            blocks.write_block_videos(
                out, kind, n_videos, seed, config=config,
                progress=lambda done, total: bar.update(done - bar.n),
            )  # fmt: skip
    return sorted(p for p in out.iterdir() if p.is_dir() and p.name.startswith("video_"))


def open_set(folders: list[Path]):
    """The :class:`~jaxpose.io.block_video.BlockVideoFolder` of each folder."""
    return [read_block_video(p) for p in folders]
