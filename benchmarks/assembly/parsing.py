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
decodes only the first N videos of each table.
"""

from __future__ import annotations

import math
import time

import jax
import numpy as np
from tqdm import tqdm

from benchmarks.assembly._scores import cached_keyframe_scores
from benchmarks.assembly._videos import cache_root, open_set, video_set
from jaxpose.eval.assembly_metrics import macro_average, video_metrics
from jaxpose.methods.assembly_parser import (
    MODALITIES,
    AssemblyModel,
    ParserSettings,
    decode,
)
from jaxpose.synth.blocks import state_sequence, video_plan

CONTROLLED_SEED, CHILD_SEED = 0, 1
FULL = {"controlled": 30, "child": 72, "child_sequences": 145, "num_rotations": 25}
QUICK = {"controlled": 6, "child": 6, "child_sequences": 12, "num_rotations": 8}
#: Pruning coefficients of the Fig. 8 sweep. Eq. 2 log-likelihoods are sums over whole images
#: (hundreds to thousands of nats between states), so the informative G are tiny:
#: log G = -690 nats at 1e-300.
PRUNE_GRID = (0.0, 1e-300, 1e-200, 1e-100, 1e-50, 1e-20, 1e-10, 1e-5, 1e-2, 0.5)


def _truth(folder) -> list:
    """The annotated state at each keyframe of ``folder``."""
    states = folder.ground_truth_states()
    frame_states = folder.ground_truth()["frame_states"]
    return [states[frame_states[f]] for f in folder.keyframes]


def _percent(metrics: dict) -> dict:
    return {k: (100.0 * v if not math.isnan(v) else None) for k, v in metrics.items()}


def _evaluate(decodes, truths, prune: float) -> tuple[dict, float]:
    """Macro-averaged metrics (percent) and mean visited fraction of ``(model, scores)``
    pairs decoded with ``prune``."""
    per_video, visited = [], []
    for (model, scores), truth in zip(decodes, truths, strict=True):
        result = decode(model, scores, prune=prune)
        per_video.append(video_metrics(result.states, truth))
        visited.append(result.visited_fraction)
    return _percent(macro_average(per_video)), float(np.mean(visited))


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


def run(
    quick: bool = False,
    kinds: tuple[str, ...] = ("controlled", "child"),
    limit: int | None = None,
    parallax: bool = True,
) -> dict:
    """Tables 1-2 and the Fig. 8 sweep (module docstring).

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
    if not isinstance(parallax, bool):  # before any video set is written
        raise ValueError(f"parallax: expected a bool, got {parallax!r}")
    size = QUICK if quick else FULL
    start = time.perf_counter()
    # registration compiles once per (grid size, template and segment capacity, channels):
    # keep the compiled code beside the cached scores, for resumed runs and the other table
    jax.config.update("jax_compilation_cache_dir", str(cache_root() / "xla"))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    controlled = open_set(video_set("controlled", size["controlled"], CONTROLLED_SEED, quick=quick))
    child = open_set(video_set("child", size["child"], CHILD_SEED, quick=quick))
    plans = [video_plan(i, CHILD_SEED) for i in range(size["child"], size["child_sequences"])]
    scripts = [state_sequence(target, "child", seed) for target, seed in plans]
    settings = ParserSettings(num_rotations=size["num_rotations"], parallax=parallax)
    key = jax.random.key(0)
    full = AssemblyModel.train(child, key, settings=settings, sequences=scripts)
    union = full.space
    table1_model = AssemblyModel.train(
        child, key, settings=settings, classifier=full.classifier, sequences=scripts,
        smoothing="none",
    )  # fmt: skip
    evaluated = {"controlled": controlled[:limit], "child": child[:limit]}
    folds = []
    held_out = range(len(evaluated["child"])) if "child" in kinds else ()
    for i in tqdm(held_out, desc="train folds", unit="fold"):
        fold = AssemblyModel.train(
            child[:i] + child[i + 1 :], key, settings=settings, classifier=full.classifier,
            sequences=scripts,
        )  # fmt: skip
        folds.append((fold, [union.index(s) for s in fold.space.states]))

    videos = {"controlled": (table1_model, evaluated["controlled"]),
              "child": (full, evaluated["child"])}  # fmt: skip
    scores, seconds, frames = {}, {}, {}
    for kind in kinds:
        scores[kind], seconds[kind], frames[kind] = _score_all(*videos[kind], kind)
    truths = {kind: [_truth(f) for f in folders] for kind, folders in evaluated.items()}

    def decodes(kind: str, modality: str) -> list:
        if kind == "controlled":
            return [(table1_model, s[modality]) for s in scores[kind]]
        return [(fold, s[modality].select(index))
                for (fold, index), s in zip(folds, scores[kind], strict=True)]  # fmt: skip

    result: dict = {kind: {} for kind in kinds}
    result["pruning"] = {kind: [] for kind in kinds}
    for kind in kinds:
        for modality in MODALITIES:
            metrics, _ = _evaluate(decodes(kind, modality), truths[kind], 0.0)
            result[kind][modality] = metrics
        for prune in tqdm(PRUNE_GRID, desc=f"pruning {kind}", unit="G"):
            metrics, visited = _evaluate(decodes(kind, "rgb"), truths[kind], prune)
            result["pruning"][kind].append(
                {"G": prune, "state_acc": metrics["state_acc"], "edge_acc": metrics["edge_acc"],
                 "visited_frac": visited}
            )  # fmt: skip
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
        "register_s_per_keyframe": sum(seconds.values()) / max(sum(frames.values()), 1),
        "total_s": time.perf_counter() - start,
    }
    return result


if __name__ == "__main__":
    import argparse
    import json
    from pathlib import Path

    from benchmarks.__main__ import write_json_atomic

    cli = argparse.ArgumentParser(description="Tables 1-2 and Fig. 8 of paper 003 alone.")
    cli.add_argument("--quick", action="store_true")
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
    options = cli.parse_args()
    out = run(quick=options.quick, kinds=tuple(options.kinds), limit=options.limit,
              parallax=options.parallax)  # fmt: skip
    print(json.dumps(out, indent=2))
    if options.json:
        write_json_atomic(Path(options.json), out)
