"""Evaluation metrics (DESIGN.md, ``jaxpose/eval``).

Submodules:

    assembly_metrics  accuracy, precision and recall of decoded assembly states at the block,
                      edge and state levels, per video and macro-averaged over videos (paper 003
                      sec. 6.1).
"""

from jaxpose.eval.assembly_metrics import (
    LEVELS,
    METRICS,
    Counts,
    annotated_states,
    frame_counts,
    macro_average,
    video_metrics,
)

__all__ = [
    "LEVELS",
    "METRICS",
    "Counts",
    "annotated_states",
    "frame_counts",
    "macro_average",
    "video_metrics",
]
