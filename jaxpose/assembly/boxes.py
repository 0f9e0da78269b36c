"""The top faces of a sub-part seen from the overhead camera (paper 003 sec. 4.1.1, 4.2.2).

Paper 003 scores a state hypothesis by registering a template of each sub-part to the image
(eq. 7). The camera looks straight down from :data:`~jaxpose.assembly.rig.CAMERA_HEIGHT_MM`
above the table, so only the top faces of the bricks are visible and a sub-part lying flat on
the table is a set of rectangles, one per top face: :class:`BlockBoxes`, built from a layout
(:func:`jaxpose.assembly.state.layout`) by :func:`boxes_from_layout`. They are plain arrays, so
the soft renderer (:func:`jaxpose.render.render_template`) and the test world's exact painter
(:func:`jaxpose.synth.top_faces.draw_top_faces`) draw the same faces without sharing code.

**Projection.** A sub-part frame (x, y on the table, z up, mm) sits with its origin on the
optical axis. A point ``(x, y)`` of a top face at height ``h`` (mm above the table) projects to
the template-pixel offset ``(u, v) = s (x, -y)`` with ``s = focal_px / (camera_height_mm - h)``
px/mm: ``u`` to the right (image columns), ``v`` down (image rows); the camera is turned 180
degrees about x, which mirrors y. :func:`footprint_centroid_px` is the area-weighted centre of
the projected faces, the reference point on which registration centres its templates.

Public API: ``BlockBoxes``, ``boxes_from_layout``, ``footprint_centroid_px``,
``rotational_symmetry``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from jaxpose._checks import check_array, check_int, check_positive, host_values
from jaxpose.assembly.blocks import LIBRARY, BlockType, check_library
from jaxpose.assembly.lattice import BlockPlacement
from jaxpose.assembly.rig import CAMERA_HEIGHT_MM, FOCAL_PX

__all__ = ["BlockBoxes", "boxes_from_layout", "footprint_centroid_px", "rotational_symmetry"]


class BlockBoxes(NamedTuple):
    """The top faces of a sub-part's bricks, padded to a fixed count ``B`` (sub-part frame, mm).

    Attributes:
        centre_mm: ``(B, 2)`` face centres ``(x, y)`` in mm.
        half_size_mm: ``(B, 2)`` half length and half width of each face in the block frame, mm.
        angle: ``(B,)`` counter-clockwise turn of each block about z, radians.
        top_mm: ``(B,)`` height of each top face above the table, mm.
        colour: ``(B, 3)`` RGB in [0, 1].
        present: ``(B,)`` False for padding rows, which are never drawn.
    """

    centre_mm: Float[Array, "B 2"]
    half_size_mm: Float[Array, "B 2"]
    angle: Float[Array, " B"]
    top_mm: Float[Array, " B"]
    colour: Float[Array, "B 3"]
    present: Bool[Array, " B"]


def boxes_from_layout(
    placements: Mapping[int, BlockPlacement],
    library: tuple[BlockType, ...] = LIBRARY,
    *,
    max_blocks: int | None = None,
) -> BlockBoxes:
    """The top faces of one sub-part from its layout (one dict of ``layout(state)``).

    Args:
        placements: block id -> :class:`BlockPlacement` in the sub-part frame (mm).
        library: the block library the ids index.
        max_blocks: pad to this many rows (default: the number of blocks), so that sub-parts
            of different sizes batch with one static shape.

    Returns:
        A :class:`BlockBoxes` of numpy float32 arrays (bool ``present``), rows in id order.

    Raises:
        ValueError: naming the argument, for an empty or non-mapping ``placements``, an id not
            in ``library``, a non-``BlockPlacement`` value or ``max_blocks`` below the count.
    """
    library = check_library(library)
    if not isinstance(placements, Mapping) or not placements:
        raise ValueError("placements: expected a non-empty mapping block id -> BlockPlacement")
    count = len(placements)
    rows = count if max_blocks is None else check_int("max_blocks", max_blocks, minimum=count)
    out = {
        "centre_mm": np.zeros((rows, 2), np.float32),
        "half_size_mm": np.ones((rows, 2), np.float32),
        "angle": np.zeros(rows, np.float32),
        "top_mm": np.zeros(rows, np.float32),
        "colour": np.zeros((rows, 3), np.float32),
        "present": np.zeros(rows, bool),
    }
    for row, (block, place) in enumerate(sorted(placements.items())):
        if not isinstance(block, int | np.integer) or not 0 <= block < len(library):
            raise ValueError(
                f"placements: block id {block!r} is not in the library (0..{len(library) - 1})"
            )
        if not isinstance(place, BlockPlacement):
            raise ValueError(
                f"placements[{block}]: expected a BlockPlacement, got {type(place).__name__}"
            )
        length, width, height = library[block].size_mm
        out["centre_mm"][row] = (place.x_mm, place.y_mm)
        out["half_size_mm"][row] = (length / 2, width / 2)
        out["angle"][row] = place.quarter_turns * np.pi / 2
        out["top_mm"][row] = place.z_mm + height
        out["colour"][row] = library[block].colour
        out["present"][row] = True
    return BlockBoxes(**out)


def _check_boxes(boxes: Any) -> BlockBoxes:
    """``boxes`` with its fields checked (a :class:`BlockBoxes` of one row count ``B``, positive
    half sizes where concrete); ``ValueError`` naming the field otherwise."""
    if not isinstance(boxes, BlockBoxes):
        raise ValueError(f"boxes: expected a BlockBoxes, got {type(boxes).__name__}")
    dims: dict[str, int] = {}
    fields = {
        "centre_mm": ("B", 2),
        "half_size_mm": ("B", 2),
        "angle": ("B",),
        "top_mm": ("B",),
        "colour": ("B", 3),
    }
    checked = {
        k: check_array(f"boxes.{k}", getattr(boxes, k), s, dims=dims) for k, s in fields.items()
    }
    present = check_array("boxes.present", boxes.present, ("B",), dims=dims, dtype="bool")
    half = host_values(checked["half_size_mm"])
    if half is not None and np.any(half <= 0):
        raise ValueError("boxes.half_size_mm: expected positive half sizes")
    return BlockBoxes(**checked, present=present)


def footprint_centroid_px(
    boxes: BlockBoxes,
    *,
    focal_px: float = FOCAL_PX,
    camera_height_mm: float = CAMERA_HEIGHT_MM,
) -> Float[Array, 2]:
    """Area-weighted centre ``(u, v)`` of the projected top faces, template px from the origin.

    Faces hidden under others count too (a cheap, pose-independent reference point: the
    registration of :mod:`jaxpose.assembly.registration` centres its templates on it).
    """
    boxes = _check_boxes(boxes)
    check_positive("focal_px", focal_px)
    check_positive("camera_height_mm", camera_height_mm)
    s = focal_px / (camera_height_mm - boxes.top_mm)
    area = jnp.where(boxes.present, 4 * boxes.half_size_mm.prod(-1) * s**2, 0.0)
    uv = boxes.centre_mm * jnp.array([1.0, -1.0]) * s[:, None]
    return (area[:, None] * uv).sum(0) / area.sum()


def rotational_symmetry(
    boxes: BlockBoxes,
    *,
    focal_px: float = FOCAL_PX,
    camera_height_mm: float = CAMERA_HEIGHT_MM,
    tol_px: float = 1e-2,
) -> int:
    """Order ``k`` (1, 2 or 4) of the template's symmetry: the turns by ``2 pi / k`` about the
    footprint centroid that map the projected top faces onto themselves.

    Eq. 7 rotates a sub-part's template about :func:`footprint_centroid_px`, so poses whose
    angles differ by a multiple of ``2 pi / k`` register the same template to the same pixels:
    a lone square brick has ``k = 4``, a lone 2x4 brick ``k = 2``. The faces are compared by
    their projected corners (within ``tol_px``), height and colour, hidden faces included; the
    stud lattice's quarter turns are the only candidates.

    Args:
        boxes: a sub-part's top faces (:func:`boxes_from_layout`).
        focal_px, camera_height_mm: the overhead camera (the rig's by default).
        tol_px: how far a turned corner may land from a corner of the same face, px.

    Returns:
        4, 2 or 1 (a host int).
    """
    boxes = _check_boxes(boxes)
    check_positive("tol_px", tol_px)
    keep = np.asarray(boxes.present, bool)
    top = np.asarray(boxes.top_mm, np.float64)[keep]
    colour = np.asarray(boxes.colour, np.float64)[keep]
    angle = np.asarray(boxes.angle, np.float64)[keep]
    half = np.asarray(boxes.half_size_mm, np.float64)[keep]
    cos, sin = np.cos(angle)[:, None], np.sin(angle)[:, None]
    signs = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], np.float64)
    dx, dy = signs[None, :, 0] * half[:, :1], signs[None, :, 1] * half[:, 1:]  # (B, 4) block frame
    corners_mm = np.asarray(boxes.centre_mm, np.float64)[keep][:, None] + np.stack(
        [cos * dx - sin * dy, sin * dx + cos * dy], -1
    )
    scale = focal_px / (camera_height_mm - top)
    corners = corners_mm * np.array([1.0, -1.0]) * scale[:, None, None]  # (B, 4, 2) px
    corners -= np.asarray(footprint_centroid_px(boxes, focal_px=focal_px,
                                                camera_height_mm=camera_height_mm))  # fmt: skip
    same_face = np.isclose(top[:, None], top[None, :], atol=1e-3) & np.all(
        np.isclose(colour[:, None], colour[None, :], atol=1e-3), -1
    )

    def maps_onto_itself(turned) -> bool:
        # corner-set distance of every turned face to every face: (B, B)
        gaps = np.abs(turned[:, None, :, None] - corners[None, :, None, :]).max(-1).min(-1).max(-1)
        return bool(np.all(((gaps <= tol_px) & same_face).any(1)))

    quarter = np.stack([-corners[..., 1], corners[..., 0]], -1)  # (u, v) -> (-v, u)
    if maps_onto_itself(quarter):
        return 4
    return 2 if maps_onto_itself(-corners) else 1
