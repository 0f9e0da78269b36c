"""Settings and inputs of paper 003's assembly parser (secs. 5.2, 5.3.2).

:class:`ParserSettings` holds the pre-processing and registration settings; the paper's are
:data:`DEFAULT_SETTINGS`, and :data:`QUICK_SETTINGS` trades rotation starts for speed (the demo
and the tests). Videos are block-video folders (:mod:`jaxpose.io.block_video`), opened and
validated once.

Public API: ``MODALITIES``, ``ParserSettings``, ``DEFAULT_SETTINGS``, ``QUICK_SETTINGS``.
"""

from __future__ import annotations

import os
from typing import Any, NamedTuple

from jaxpose._checks import (
    check_int,
    check_nonnegative,
    check_probability,
)
from jaxpose.assembly.registration import NUM_ROTATIONS
from jaxpose.io.block_video import BlockVideoFolder, read_block_video
from jaxpose.vision.pixel_classifier import (
    DEFAULT_MIN_SATURATION,
)
from jaxpose.vision.plane import (
    DEFAULT_INLIER_MM,
    DEFAULT_MIN_HEIGHT_MM,
)

__all__ = [
    "MODALITIES",
    "ParserSettings",
    "DEFAULT_SETTINGS",
    "QUICK_SETTINGS",
]


MODALITIES = ("rgb", "depth", "combined")
_STAGES = ("plane", "classify", "segment", "register", "decode")


class ParserSettings(NamedTuple):
    """Pre-processing and registration settings (secs. 5.2, 5.3.2).

    Attributes:
        left_fraction: share of the image width masked on the left (sec. 5.2.1); those columns
            are also missing data for the registration.
        min_height_mm: foreground height above the table plane, mm (sec. 5.2.1 and the depth
            threshold of 5.2.2).
        inlier_mm: RANSAC inlier band of the plane fit, mm.
        min_saturation: HSV saturation below which a pixel is background (sec. 5.2.2).
        num_rotations: rotation starts per proposal centroid (25 in sec. 5.3.2).
        coarse_to_fine: register on a coarse image level first and refine the best starts
            (``jaxpose.assembly.registration``; a deviation from sec. 5.3.2 for speed).
        parallax: move each height layer of a multi-level sub-part by its own parallax about
            the video's principal point (``jaxpose.assembly.parallax``, an extension of eq.
            7); off by default: it fixes the depth registration of tall towers far from the
            optical axis, but grows the template grids of multi-level sub-parts and costs
            several times the registration time.
        plane_seed: seed of the RANSAC samples (the fit is deterministic per frame).
    """

    left_fraction: float = 0.1
    min_height_mm: float = DEFAULT_MIN_HEIGHT_MM
    inlier_mm: float = DEFAULT_INLIER_MM
    min_saturation: float = DEFAULT_MIN_SATURATION
    num_rotations: int = NUM_ROTATIONS
    coarse_to_fine: bool = True
    parallax: bool = False
    plane_seed: int = 0


DEFAULT_SETTINGS = ParserSettings()
"""The paper's settings (25 rotations, left tenth masked, the vision layer's thresholds)."""

QUICK_SETTINGS = DEFAULT_SETTINGS._replace(num_rotations=8)
"""The paper's settings with 8 rotation starts: ``jaxpose assembly --demo`` and the tests, which
thereby share their compiled registration programs."""


def _check_settings(settings: Any) -> ParserSettings:
    if not isinstance(settings, ParserSettings):
        raise ValueError(f"settings: expected a ParserSettings, got {type(settings).__name__}")
    check_probability("settings.left_fraction", settings.left_fraction)
    check_nonnegative("settings.min_height_mm", settings.min_height_mm)
    check_nonnegative("settings.inlier_mm", settings.inlier_mm)
    check_probability("settings.min_saturation", settings.min_saturation)
    check_int("settings.num_rotations", settings.num_rotations, minimum=1)
    if not isinstance(settings.coarse_to_fine, bool):
        raise ValueError(
            f"settings.coarse_to_fine: expected a bool, got {settings.coarse_to_fine!r}"
        )
    if not isinstance(settings.parallax, bool):
        raise ValueError(f"settings.parallax: expected a bool, got {settings.parallax!r}")
    check_int("settings.plane_seed", settings.plane_seed, minimum=0)
    return settings


def _open(video: Any, name: str = "video") -> BlockVideoFolder:
    """A :class:`BlockVideoFolder` from itself or a folder path (validated on opening)."""
    if isinstance(video, BlockVideoFolder):
        return video
    if isinstance(video, str | os.PathLike):
        return read_block_video(video)
    raise ValueError(f"{name}: expected a video folder path or BlockVideoFolder, got {video!r}")
