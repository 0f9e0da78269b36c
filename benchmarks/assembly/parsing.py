"""Part ``parsing`` of suite ``assembly``: paper 003's Tables 1-2 and Fig. 8 on the test world.

Data (``benchmarks/assembly/_videos.py``, written once into a cache folder):

* controlled: 30 videos (``jaxpose synth blocks --kind controlled --videos 30 --seed 0``), five
  of each target model (sec. 5.1.1);
* child's play: 145 annotated state sequences (``--kind child --seed 1``) of which the first 72
  are rendered videos with keyframes and the other 73 are scripts only
  (:func:`jaxpose.synth.blocks.state_sequence`), as the paper's 145 videos with 72 keyframed
  (sec. 6.1.2).

Protocol (sec. 6.1):

* one blocks/hands pixel classifier (sec. 5.2.2), fitted on the 72 child videos' proxy set
  (hand-free keyframes, action frames), pre-processes every video. The paper's proxy set also
  mixed test keyframes with 30 child videos, so its cross-validation shares the classifier
  across folds too; here no controlled frame is used for it at all;
* Table 1 (``controlled``): the model is trained on the full child set (states and keyframe
  transitions of all 145 sequences, no transition smoothing: the paper smooths "when predicting
  on the child's play dataset", sec. 5.3.2) and decodes every controlled video;
* Table 2 (``child``): leave-one-video-out over the 72 keyframed child videos, each fold trained
  on the other 144 sequences with the empty-state smoothing of sec. 5.3.2;
* every video is decoded at its keyframes (one per state, sec. 5.1) with G = 0, and scored at
  the block, edge and state levels (``jaxpose.eval.assembly_metrics``), macro-averaged over
  videos, in percent;
* Fig. 8 (``pruning``): the same decodes for a sweep of the pruning coefficient G, with the
  mean share of the state space in the hypothesis sets (``visited_frac``).
* ``unseen_states``: the rgb decodes at G = 0 with their keyframes split by whether the true
  state is in the decoding model's state space (:func:`seen_split`): in Table 2 a state that only
  the held-out video reaches is in no fold's space, so those keyframes cannot be right at the
  state level.

Combined RGB-D (``jaxpose.methods.assembly.fusion``): ``combined_sum`` is the paper's sum of the
RGB and depth log-likelihoods (sec. 5.3.2), ``combined`` the sum with the depth term weighted by
``w`` from ``DEPTH_WEIGHTS``, chosen on training videos only (``fusion``):

* Table 2: for each held-out video i, nested leave-one-out over the other keyframed child
  videos j: each j is decoded at every ``w`` by a model trained without i and j, and fold i
  takes the ``w`` with the best macro state accuracy over them (``select_depth_weight``; the
  edge and block precisions break ties, then the larger ``w``). No figure of video i, and no
  state space or transition model that saw its sequence, enters its choice (the pixel
  classifier is every fold's, as above);
* Table 1: the ``w`` with the best leave-one-out figures over the keyframed child videos, the
  training set of Table 1 (``fusion.child_loo``, each video decoded by its own fold). So
  ``--kinds controlled`` needs the child videos' scores too.

Every keyframe's states are registered once per modality (``settings.coarse_to_fine``, the
default coarse-to-fine search of ``jaxpose.assembly.registration``, with the parallax of the
height layers of multi-level sub-parts unless ``--no-parallax``), over the union state space
(the full child set's), and each fold decodes the columns of its own states: a state's score does
not depend on the rest of the space (eq. 2 with the Hungarian assignment per hypothesis). Only
states reachable from the empty state are registered (``reachable_only``), which does not change
any decode at any G. Each video's scores are cached as soon as they are computed
(``_scores.py``), so an interrupted run resumes where it stopped (``register_s_per_keyframe``
is from the timings stored with the scores, whichever run computed them).
``python -m benchmarks.assembly.parsing --kinds controlled`` runs Table 1 alone; ``--limit N``
decodes only the first N videos of each table; ``--quick`` and ``--smoke`` take smaller sets
(:data:`SIZES`); ``--fill`` only fills the score cache on a dask
cluster (:func:`fill_scores`: by default a local one of one single-threaded worker per core,
or ``--scheduler ADDRESS``) before a run that decodes them all from the cache.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import itertools
import math
import os
import time
from typing import NamedTuple

import jax
import numpy as np
from tqdm import tqdm

from benchmarks.assembly import _scores
from benchmarks.assembly._scores import cached_keyframe_scores
from benchmarks.assembly._videos import cache_root, open_set, video_set
from jaxpose._atomic import atomic_savez
from jaxpose.eval.assembly_metrics import (
    annotated_states,
    frame_counts,
    macro_average,
    video_metrics,
)
from jaxpose.methods.assembly import (
    DEPTH_WEIGHTS,
    AssemblyModel,
    ParserSettings,
    VideoScores,
    combine,
    decode,
    select_depth_weight,
)
from jaxpose.methods.assembly.store import ScoreKey
from jaxpose.synth.block_scripts import state_sequence, video_plan

CONTROLLED_SEED, CHILD_SEED = 0, 1
#: Set sizes by name: the protocol (``full``), ``--quick`` (minutes of scoring) and ``--smoke``
#: (the smallest run through every step of the harness, one short controlled video: its tests).
#: The quick and smoke sets film every state for a shorter time (``_videos.video_set``).
SIZES = {
    "full": {"controlled": 30, "child": 72, "child_sequences": 145, "num_rotations": 25},
    "quick": {"controlled": 6, "child": 6, "child_sequences": 12, "num_rotations": 8},
    "smoke": {"controlled": 1, "child": 2, "child_sequences": 3, "num_rotations": 8},
}
#: Pruning coefficients of the Fig. 8 sweep. Eq. 2 log-likelihoods are sums over whole images
#: (hundreds to thousands of nats between states), so the informative G are tiny:
#: log G = -690 nats at 1e-300.
PRUNE_GRID = (0.0, 1e-300, 1e-200, 1e-100, 1e-50, 1e-20, 1e-10, 1e-5, 1e-2, 0.5)
#: The rows of Tables 1-2: ``combined`` with the cross-validated depth weight, ``combined_sum``
#: the paper's sum (module docstring).
ROWS = ("rgb", "depth", "combined", "combined_sum")


class Setup(NamedTuple):
    """The video sets, the child scripts, the settings and the two trained models of :func:`run`."""

    controlled: list
    child: list
    scripts: list
    settings: ParserSettings
    key: jax.Array
    full: AssemblyModel  #: trained on all 145 child sequences (Table 2's scorer, union space)
    table1_model: AssemblyModel  #: the same without transition smoothing (Table 1)


def _size(size) -> str:
    if size not in SIZES:  # before any video set is written
        raise ValueError(f"size: expected one of {sorted(SIZES)}, got {size!r}")
    return size


def size_of(quick: bool) -> str:
    """The name in :data:`SIZES` of the suite's ``run(quick)``."""
    return "quick" if quick else "full"


def _check_parallax(parallax) -> None:
    if not isinstance(parallax, bool):  # before any video set is written
        raise ValueError(f"parallax: expected a bool, got {parallax!r}")


@functools.cache
def prepare(size: str, parallax: bool) -> Setup:
    """Write the sets of ``size`` (a key of :data:`SIZES`) if missing, and train the models
    that score them (module docstring); once per process (the suite's parts share it)."""
    _check_parallax(parallax)
    quick = _size(size) != "full"
    counts = SIZES[size]
    # registration compiles once per (grid size, template and segment capacity, channels):
    # keep the compiled code beside the cached scores, for resumed runs and the other table
    jax.config.update("jax_compilation_cache_dir", str(cache_root() / "xla"))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    controlled = open_set(
        video_set("controlled", counts["controlled"], CONTROLLED_SEED, quick=quick)
    )
    child = open_set(video_set("child", counts["child"], CHILD_SEED, quick=quick))
    plans = [video_plan(i, CHILD_SEED) for i in range(counts["child"], counts["child_sequences"])]
    scripts = [state_sequence(target, "child", seed) for target, seed in plans]
    settings = ParserSettings(num_rotations=counts["num_rotations"], parallax=parallax)
    key = jax.random.key(0)
    full = AssemblyModel.train(child, key, settings=settings, sequences=scripts)
    table1_model = AssemblyModel.train(
        child, key, settings=settings, classifier=full.classifier, sequences=scripts,
        smoothing="none",
    )  # fmt: skip
    return Setup(controlled, child, scripts, settings, key, full, table1_model)


#: XLA:CPU flags of a ``--fill`` worker: one thread each, so that one worker per core neither
#: oversubscribes the cores nor changes its floats with the machine's load.
SINGLE_THREADED_XLA = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


@contextlib.contextmanager
def _client(workers: int | None, scheduler: str | None):
    """A dask client on ``scheduler``, or on a local cluster of ``workers`` single-threaded
    worker processes (default: one per core) pinned to :data:`SINGLE_THREADED_XLA`, sharing
    the compilation cache of the benchmark."""
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        with Client(scheduler) as client:
            yield client
        return
    env = {
        "XLA_FLAGS": SINGLE_THREADED_XLA,
        "OMP_NUM_THREADS": "1",
        "JAX_COMPILATION_CACHE_DIR": str(cache_root() / "xla"),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "1.0",
    }
    # the worker processes are spawned while the cluster starts, and a spawned process imports
    # this module (so jax) before the nanny applies ``env``: they inherit it from here instead
    saved = {name: os.environ.get(name) for name in env}
    os.environ.update(env)
    try:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, env=env, dashboard_address=None)  # fmt: skip
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
    with cluster, Client(cluster) as client:
        yield client


def fill_scores(
    *,
    size: str = "full",
    parallax: bool = True,
    kinds: tuple[str, ...] = ("controlled", "child"),
    limit: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
) -> int:
    """Compute the stored scores of every video of ``kinds`` (the first ``limit`` of each)
    that is not yet stored, on a dask cluster, without decoding; returns how many videos were
    scored.

    Each video is one task (``_scores.score_video_arrays``) on a worker; this process writes
    each finished video's file atomically as it arrives, so an interrupted fill keeps every
    finished video and a rerun skips them. The scores are those :func:`run` would compute: the
    same models (:func:`prepare`) and the same key (``_scores.py``), under the environment tag
    of the worker that computed them. With ``scheduler`` the workers of that cluster must see
    the video sets' folders (the same ``$JAXPOSE_CACHE``) and should run single-threaded XLA
    (:data:`SINGLE_THREADED_XLA`).
    """
    setup = prepare(size, parallax)
    work = []
    if "controlled" in kinds:
        work += [(setup.table1_model, f) for f in setup.controlled[:limit]]
    if "child" in kinds:
        work += [(setup.full, f) for f in setup.child[:limit]]
    todo = [(model, folder) for model, folder in work if _scores.stored(model, folder) is None]
    if not todo:
        return 0
    from dask.distributed import as_completed

    with _client(workers, scheduler) as client:
        models = {id(m): client.scatter(m, broadcast=True, hash=False)
                  for m in {id(m): m for m, _ in todo}.values()}  # fmt: skip
        futures = {client.submit(_scores.score_video_arrays, models[id(model)], str(folder.root),
                                 pure=False): (model, folder)
                   for model, folder in todo}  # fmt: skip
        with tqdm(total=len(futures), desc="fill scores", unit="video", miniters=1) as bar:
            for future in as_completed(futures):
                model, folder = futures[future]
                environment, arrays = future.result()
                key = dataclasses.replace(ScoreKey.of(model, folder), environment=environment)
                atomic_savez(_scores.cache() / key.path, arrays)
                bar.update(1)
    return len(todo)


def _truth(folder) -> list:
    """The annotated state at each keyframe of ``folder``."""
    return annotated_states(folder, folder.keyframes)


def _percent(metrics: dict) -> dict:
    return {k: (100.0 * v if not math.isnan(v) else None) for k, v in metrics.items()}


def _decode_all(decodes, prune: float) -> list:
    """The ``decode`` result of each ``(model, scores)`` pair with ``prune``."""
    return [decode(model, scores, prune=prune) for model, scores in decodes]


def _evaluate(results, truths) -> tuple[dict, float]:
    """Macro-averaged metrics (percent) and mean visited fraction of decode ``results``."""
    per_video = [video_metrics(r.states, truth) for r, truth in zip(results, truths, strict=True)]
    return _percent(macro_average(per_video)), float(np.mean([r.visited_fraction for r in results]))


def seen_split(preds, truths, spaces) -> dict:
    """Keyframe-pooled state accuracy and edge precision (percent), split by whether each
    keyframe's true state is *seen*, i.e. in the state space of the model that decoded it.

    The state spaces are the states of the training sequences (sec. 5.3.2), so a keyframe whose
    true state only the held-out video reaches is *unseen*: no decode can get it right at the
    state level, and its edges come from the nearest seen state. The split shows how much of a
    table's error is the closed state space rather than the observation model.

    Args:
        preds: per video, the decoded state of each keyframe.
        truths: per video, the annotated state of the same keyframes.
        spaces: per video, the states of the decoding model's space.

    Returns:
        ``{"seen": {...}, "unseen": {...}}``, each with ``keyframes`` (count), ``state_acc``
        (exactly right keyframes) and ``edge_prec`` (sum TP / sum (TP + FP) over its keyframes,
        unordered block pairs as in ``jaxpose.eval.assembly_metrics``); a ratio over no
        keyframe or no predicted pair is None.
    """
    pooled = {group: np.zeros(4, np.int64) for group in ("seen", "unseen")}  # n, right, tp, fp
    for pred, truth, space in zip(preds, truths, spaces, strict=True):
        edges = frame_counts(pred, truth)["edge"]
        known = set(space)
        for t, (p, s) in enumerate(zip(pred, truth, strict=True)):
            pooled["seen" if s in known else "unseen"] += (1, p == s, edges.tp[t], edges.fp[t])

    def percent(num, den):
        return 100.0 * float(num) / float(den) if den else None

    return {group: {"keyframes": int(n), "state_acc": percent(right, n),
                    "edge_prec": percent(tp, tp + fp)}
            for group, (n, right, tp, fp) in pooled.items()}  # fmt: skip


def _score_all(model: AssemblyModel, folders, desc: str) -> tuple[list[dict], float, int]:
    """Keyframe scores of every video in every modality; registration seconds; keyframes."""
    out, seconds, keyframes = [], 0.0, 0
    # miniters=1: cached videos load in milliseconds, and tqdm's adaptive interval would
    # then stay silent for as many computed videos (minutes each) as it skipped cached ones
    for folder in tqdm(folders, desc=desc, unit="video", miniters=1):
        scores = cached_keyframe_scores(model, folder)
        out.append(scores)
        seconds += scores["combined"].timings["register"]
        keyframes += len(scores["combined"].frames)
    return out, seconds, keyframes


def _video_figures(model: AssemblyModel, scores: VideoScores, truth) -> dict:
    """The metrics of one video decoded with G = 0."""
    return video_metrics(decode(model, scores, prune=0.0).states, truth)


def _weight_figures(model, index, scores: dict, truth) -> dict[float, dict]:
    """``{w: metrics}`` of one video's ``combine(scores, w)`` decoded by ``model``, whose
    states are ``index`` in the space of ``scores``."""
    return {w: _video_figures(model, combine(scores, w).select(index), truth)
            for w in DEPTH_WEIGHTS}  # fmt: skip


def _depth_weights(scores: list[dict], truths: list, folds: list, train_without, union, *,
                   nested: bool):  # fmt: skip
    """The depth weights of the ``combined`` rows (module docstring).

    Returns the leave-one-out figures ``{w: macro metrics}`` of ``folds`` over the child
    videos (Table 1's choice) and, with ``nested``, the nested leave-one-out choice of each
    fold (Table 2's; else an empty list).
    """
    loo = [_weight_figures(fold, index, s, truth)
           for (fold, index), s, truth in zip(folds, scores, truths, strict=True)]  # fmt: skip
    curve = {w: macro_average([figures[w] for figures in loo]) for w in DEPTH_WEIGHTS}
    n = len(scores) if nested else 0
    inner: list[dict[int, dict]] = [{} for _ in range(n)]  # inner[i][j]: fold i validates on j
    pairs = itertools.combinations(range(n), 2)
    for i, j in tqdm(pairs, total=n * (n - 1) // 2, desc="depth weight folds", unit="pair",
                     miniters=1):  # fmt: skip
        model = train_without({i, j})
        index = [union.index(s) for s in model.space.states]
        inner[i][j] = _weight_figures(model, index, scores[j], truths[j])
        inner[j][i] = _weight_figures(model, index, scores[i], truths[i])
    chosen = [
        select_depth_weight(
            {w: macro_average([figures[w] for figures in inner[i].values()]) for w in DEPTH_WEIGHTS}
        )
        if inner[i]
        else 1.0  # no other video to choose on: the paper's sum
        for i in range(n)
    ]
    return curve, chosen


def run(
    quick: bool = False,
    kinds: tuple[str, ...] = ("controlled", "child"),
    limit: int | None = None,
    parallax: bool = True,
    size: str | None = None,
) -> dict:
    """Tables 1-2 and the Fig. 8 sweep (module docstring) on the sets of ``size`` (a key of
    :data:`SIZES`; default ``"quick"`` with ``quick``, else ``"full"``).

    ``kinds`` selects the tables; ``limit`` decodes and scores only the first ``limit`` videos
    of each (a partial table, e.g. from the videos already in the score cache; training is
    unchanged). The full protocol is ``limit=None``. ``parallax`` (default) registers
    multi-level sub-parts with the parallax of their layers (``ParserSettings.parallax``, an
    extension of eq. 7); ``False`` is eq. 7's single rigid motion as the paper.
    """
    if limit is not None and (not isinstance(limit, int) or limit < 1):
        raise ValueError(f"limit: expected a positive int or None, got {limit!r}")
    for kind in kinds:
        if kind not in ("controlled", "child"):
            raise ValueError(f"kinds: expected 'controlled' and/or 'child', got {kind!r}")
    _check_parallax(parallax)
    size = size_of(quick) if size is None else size
    start = time.perf_counter()
    controlled, child, scripts, settings, key, full, table1_model = prepare(size, parallax)
    union = full.space
    evaluated = {"controlled": controlled[:limit], "child": child[:limit]}

    def train_without(held_out: set[int]) -> AssemblyModel:
        """A Table 2 model trained on every child sequence but those of ``held_out`` videos."""
        kept = [folder for k, folder in enumerate(child) if k not in held_out]
        return AssemblyModel.train(kept, key, settings=settings, classifier=full.classifier,
                                   sequences=scripts)  # fmt: skip

    # the child folds serve Table 2 and the depth weight of both tables
    folds = []
    for i in tqdm(range(len(evaluated["child"])), desc="train folds", unit="fold"):
        fold = train_without({i})
        folds.append((fold, [union.index(s) for s in fold.space.states]))

    videos = {"controlled": (table1_model, evaluated["controlled"]),
              "child": (full, evaluated["child"])}  # fmt: skip
    scores, seconds, frames = {}, {}, {}
    for kind in ("controlled", "child"):
        if kind in kinds or kind == "child":
            scores[kind], seconds[kind], frames[kind] = _score_all(*videos[kind], kind)
    truths = {kind: [_truth(f) for f in folders] for kind, folders in evaluated.items()}
    loo, chosen = _depth_weights(scores["child"], truths["child"], folds, train_without, union,
                                 nested="child" in kinds)  # fmt: skip
    weights = {"controlled": select_depth_weight(loo), "child": chosen}

    def row_scores(kind: str, row: str) -> list[VideoScores]:
        if row == "combined":
            per_video = weights[kind] if kind == "child" else [weights[kind]] * len(scores[kind])
            return [combine(s, w) for s, w in zip(scores[kind], per_video, strict=True)]
        return [s["combined" if row == "combined_sum" else row] for s in scores[kind]]

    def decodes(kind: str, row: str) -> list:
        if kind == "controlled":
            return [(table1_model, s) for s in row_scores(kind, row)]
        return [(fold, s.select(index))
                for (fold, index), s in zip(folds, row_scores(kind, row), strict=True)]  # fmt: skip

    result: dict = {kind: {} for kind in kinds}
    result["pruning"] = {kind: [] for kind in kinds}
    result["unseen_states"] = {}
    for kind in kinds:
        rgb = decodes(kind, "rgb")
        exact = _decode_all(rgb, 0.0)  # the rgb row, G = 0 of the sweep and the unseen split
        for row in ROWS:
            results = exact if row == "rgb" else _decode_all(decodes(kind, row), 0.0)
            result[kind][row], _ = _evaluate(results, truths[kind])
        result["unseen_states"][kind] = seen_split(
            [r.states for r in exact], truths[kind], [model.space.states for model, _ in rgb]
        )
        for prune in tqdm(PRUNE_GRID, desc=f"pruning {kind}", unit="G"):
            results = exact if prune == 0.0 else _decode_all(rgb, prune)
            metrics, visited = _evaluate(results, truths[kind])
            result["pruning"][kind].append(
                {"G": prune, "state_acc": metrics["state_acc"], "edge_acc": metrics["edge_acc"],
                 "visited_frac": visited}
            )  # fmt: skip
    result["fusion"] = {
        "depth_weights": list(DEPTH_WEIGHTS),
        "controlled": weights["controlled"],
        "child": weights["child"],
        "child_loo": [{"depth_weight": w, **_percent(loo[w])} for w in DEPTH_WEIGHTS],
    }
    seen = {kind: {s for t in truths[kind] for s in t} for kind in truths}
    child_states = {s for f in child for s in f.ground_truth_states()}
    child_states |= {s for seq in scripts for s in seq}
    result["n_states"] = {
        "controlled": len({s for f in controlled for s in f.ground_truth_states()}),
        "child": len(child_states),
        "space": len(union),
        "controlled_keyframe_states_in_space": len(seen["controlled"] & set(union.states)),
    }
    result["data"] = {
        "controlled_videos": len(controlled),
        "child_videos": len(child),
        "evaluated_videos": {kind: len(evaluated[kind]) for kind in kinds},
        "child_sequences": len(child) + len(scripts),
        "keyframes": frames,
        "num_rotations": settings.num_rotations,
        "coarse_to_fine": settings.coarse_to_fine,
        "parallax": settings.parallax,
        "register_s_per_keyframe": sum(seconds[k] for k in kinds)
        / max(sum(frames[k] for k in kinds), 1),
        "total_s": time.perf_counter() - start,
    }
    return result


if __name__ == "__main__":
    import argparse
    import json
    from pathlib import Path

    from jaxpose._atomic import write_json_atomic

    cli = argparse.ArgumentParser(description="Tables 1-2 and Fig. 8 of paper 003 alone.")
    sizes = cli.add_mutually_exclusive_group()
    sizes.add_argument("--quick", action="store_const", dest="size", const="quick",
                       help=f"the quick sets {SIZES['quick']}")  # fmt: skip
    sizes.add_argument("--smoke", action="store_const", dest="size", const="smoke",
                       help=f"the smallest sets {SIZES['smoke']}")  # fmt: skip
    cli.add_argument("--kinds", nargs="+", default=["controlled", "child"],
                     choices=["controlled", "child"])  # fmt: skip
    cli.add_argument("--limit", type=int, help="decode only the first LIMIT videos of each kind")
    cli.add_argument(
        "--parallax",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="move the layers of multi-level sub-parts by their parallax (default; "
        "--no-parallax: eq. 7's single rigid motion, as the paper)",
    )
    cli.add_argument("--json", help="write the result here")
    cli.add_argument(
        "--fill",
        action="store_true",
        help="only fill the score cache on a dask cluster (a later run without --fill decodes "
        "from the cache)",
    )
    cli.add_argument(
        "--workers", type=int, help="--fill: local single-threaded workers (default: one per core)"
    )
    cli.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="--fill: the scheduler of an existing dask cluster, e.g. tcp://host:8786",
    )
    options = cli.parse_args()
    if options.fill:
        computed = fill_scores(size=options.size or "full", parallax=options.parallax,
                               kinds=tuple(options.kinds), limit=options.limit,
                               workers=options.workers, scheduler=options.scheduler)  # fmt: skip
        print(f"fill: {computed} videos scored")
        raise SystemExit(0)
    out = run(kinds=tuple(options.kinds), limit=options.limit, parallax=options.parallax,
              size=options.size or "full")  # fmt: skip
    print(json.dumps(out, indent=2))
    if options.json:
        write_json_atomic(Path(options.json), out, sort_keys=True)
