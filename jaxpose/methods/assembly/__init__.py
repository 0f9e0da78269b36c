"""Paper 003's assembly parser: an RGB-D video folder to its decoded sequence of assembly states.

The pieces live in the lower layers; this package trains them together and runs them in order.

Submodules:

    settings    ``ParserSettings`` (pre-processing and registration, secs. 5.2, 5.3.2), the
                paper's ``DEFAULT_SETTINGS`` and the demo's ``QUICK_SETTINGS``.
    preprocess  sec. 5.2 on one frame (``preprocess_frame``): table plane, foreground, pixel
                classes, SLIC voting and object proposals (``Preprocessed``).
    training    ``AssemblyModel.train``: state space, keyframe and frame transition models
                (sec. 5.3.2) and the blocks/hands pixel classifier (sec. 5.2.2).
    scoring     eq. 2 scores of every state at every parsed frame after registering its
                sub-parts (eq. 7): ``score_modalities``, ``score_video``, ``VideoScores``;
                ``SCORER_VERSION``, the key of cached scores.
    decoding    Viterbi max-sum (eq. 5) with beam pruning (eq. 6): ``decode``, ``parse_video``,
                ``ParseResult``.
    overlays    ``overlay`` of registered templates and ``parse_video_folder`` (the JSON-ready
                result and PNGs of ``jaxpose assembly``).
    fusion      combined RGB-D scores with a weighted depth term (``combine``; weight 1 is the
                paper's sum of sec. 5.3.2) and its choice on training videos
                (``select_depth_weight``).
    store       cached keyframe scores keyed by ``SCORER_VERSION``, the model's arrays and the
                jax versions; ``reproduce`` re-scores a sample to catch a stale archive.

Images: RGB uint8 (``[0, 1]`` floats inside), depth in mm (NaN = missing), pixel ``(x, y)`` =
(column, row). Registered poses are ``(theta [rad], tx [px], ty [px])`` of eq. 7.
"""

from jaxpose.methods.assembly.decoding import ParseResult, decode, parse_video
from jaxpose.methods.assembly.fusion import DEPTH_WEIGHTS, combine, select_depth_weight
from jaxpose.methods.assembly.overlays import overlay, parse_video_folder
from jaxpose.methods.assembly.preprocess import Preprocessed, preprocess_frame
from jaxpose.methods.assembly.scoring import (
    SCORER_VERSION,
    VideoScores,
    score_modalities,
    score_video,
)
from jaxpose.methods.assembly.settings import (
    DEFAULT_SETTINGS,
    MODALITIES,
    QUICK_SETTINGS,
    ParserSettings,
)
from jaxpose.methods.assembly.training import AssemblyModel

__all__ = [
    "MODALITIES",
    "ParserSettings",
    "DEFAULT_SETTINGS",
    "QUICK_SETTINGS",
    "AssemblyModel",
    "Preprocessed",
    "preprocess_frame",
    "SCORER_VERSION",
    "VideoScores",
    "score_modalities",
    "score_video",
    "ParseResult",
    "decode",
    "parse_video",
    "overlay",
    "parse_video_folder",
    "DEPTH_WEIGHTS",
    "combine",
    "select_depth_weight",
]
