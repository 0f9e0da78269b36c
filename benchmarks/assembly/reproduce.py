"""Part ``reproduce`` of suite ``assembly``: are the stored keyframe scores still this code's?

The score key (``jaxpose.methods.assembly.store``) trusts ``SCORER_VERSION``, which is bumped by
hand. This part re-scores a sample of the stored scores of both tables with the current code
(``assembly_store.reproduce``: a few videos per set spread over the set, a few keyframes per
video, a few states per keyframe) and fails when any log-likelihood differs by more than a
relative ``LOG_LIK_RTOL`` or any pose coordinate by more than ``POSE_ATOL``, so that a stale
archive is caught instead of decoded. ``--quick`` checks the quick sets (scoring their first
controlled video first when nothing of them is stored yet).

``python -m benchmarks.assembly.reproduce [--quick] [--json F]`` exits 1 when the check fails.
"""

from __future__ import annotations

import numpy as np
from tqdm import tqdm

from benchmarks.assembly import _scores
from benchmarks.assembly.parsing import prepare, size_of
from jaxpose.methods.assembly.store import LOG_LIK_RTOL, POSE_ATOL, read_scores, reproduce

#: Videos per set, keyframes per video, states per keyframe re-scored.
SAMPLE = {"videos": 2, "keyframes": 2, "states": 4}
QUICK_SAMPLE = {"videos": 1, "keyframes": 2, "states": 3}


def _spread(items: list, count: int) -> list:
    """``count`` of ``items`` spread evenly, first and last included (all if fewer)."""
    if count >= len(items):
        return items
    return [items[i] for i in np.linspace(0, len(items) - 1, count).round().astype(int)]


def run(quick: bool = False) -> dict:
    """``{"reproduce": {"passed", "tolerance", "videos": [...]}}`` (module docstring)."""
    sample = QUICK_SAMPLE if quick else SAMPLE
    setup = prepare(size_of(quick), True)
    sets = (
        ("controlled", setup.table1_model, setup.controlled),
        ("child", setup.full, setup.child),
    )
    chosen = []
    for _, model, folders in sets:
        have = [
            (folder, path)
            for folder in folders
            if (path := _scores.stored(model, folder)) is not None
        ]
        chosen += [(model, folder, path) for folder, path in _spread(have, sample["videos"])]
    if quick and not chosen:  # nothing of the quick sets stored yet: store one video first
        _scores.cached_keyframe_scores(setup.table1_model, setup.controlled[0])
        chosen = [
            (
                setup.table1_model,
                setup.controlled[0],
                _scores.stored(setup.table1_model, setup.controlled[0]),
            )
        ]
    videos = []
    for model, folder, path in tqdm(chosen, desc="reproduce", unit="video", miniters=1):
        result = reproduce(
            model, folder, read_scores(path), keyframes=sample["keyframes"], states=sample["states"]
        )
        videos.append(
            {
                "video": f"{folder.root.parent.name}/{folder.root.name}",
                "pairs": result.pairs,
                "mismatches": [m._asdict() for m in result.mismatches],
            }
        )
    return {
        "reproduce": {
            "passed": bool(videos) and all(not v["mismatches"] for v in videos),
            "tolerance": {"log_lik_rtol": LOG_LIK_RTOL, "pose_atol": POSE_ATOL},
            "sample": sample,
            "videos": videos,
        }
    }


if __name__ == "__main__":
    import argparse
    import json
    from pathlib import Path

    from benchmarks.__main__ import write_json_atomic

    cli = argparse.ArgumentParser(description="Re-score a sample of the stored scores.")
    cli.add_argument("--quick", action="store_true")
    cli.add_argument("--json", help="write the result here")
    options = cli.parse_args()
    out = run(quick=options.quick)
    print(json.dumps(out, indent=2))
    if options.json:
        write_json_atomic(Path(options.json), out)
    raise SystemExit(0 if out["reproduce"]["passed"] else 1)
