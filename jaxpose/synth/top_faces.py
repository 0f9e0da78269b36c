"""Exact polygon painter of block top faces: a reference image of a sub-part (paper 003).

Paper 003 registers soft templates of a sub-part (sec. 4.1.1, :mod:`jaxpose.render.templates`)
to overhead images by a planar rigid motion in pixel coordinates (sec. 4.2.2 eq. 7). This module
paints the same top faces as hard polygons (scikit-image ``draw.polygon``: every pixel whose
centre lies inside a face takes that face's colour and height), independently of the soft
renderer, so registration tests and benchmarks have a frame whose true pose is known.

Conventions are those of :mod:`jaxpose.assembly.boxes`: a top face at height ``h`` (mm above
the table) projects with ``s = FOCAL_PX / (CAMERA_HEIGHT_MM - h)`` px/mm (the rig's camera,
:mod:`jaxpose.assembly.rig`), a sub-part point ``(x, y)`` to the template offset ``s (x, -y)``
relative to the footprint centroid (the area-weighted centre of the projected faces, computed
here in float64, as :func:`jaxpose.assembly.boxes.footprint_centroid_px` defines it), and
``pose = (theta, tx, ty)`` puts the template offset ``u`` at image pixel ``R(theta) u + tau``
(eq. 7). Faces are painted lowest first, so a higher face covers a lower one, as seen from
above.

Public API: ``draw_top_faces``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from skimage.draw import polygon

from jaxpose._checks import check_array, host_values
from jaxpose.assembly.boxes import BlockBoxes
from jaxpose.assembly.rig import CAMERA_HEIGHT_MM, FOCAL_PX

__all__ = ["draw_top_faces"]


def _writable(name: str, array: Any, ndim: int) -> np.ndarray:
    if not isinstance(array, np.ndarray) or not np.issubdtype(array.dtype, np.floating):
        raise ValueError(f"{name}: expected a writable floating numpy array (painted in place)")
    if array.ndim != ndim or not array.flags.writeable:
        raise ValueError(f"{name}: expected a writable {ndim}-D array, got shape {array.shape}")
    return array


def draw_top_faces(image: np.ndarray, depth: np.ndarray, boxes: BlockBoxes, pose: Any) -> None:
    """Paint ``boxes``' top faces into ``image`` and ``depth`` in place (module docstring).

    Args:
        image: ``(H, W, 3)`` float RGB numpy array; painted pixels take the face colour.
        depth: ``(H, W)`` float numpy array; painted pixels take the face's height above the
            table in mm.
        boxes: the sub-part's top faces (:func:`jaxpose.assembly.boxes.boxes_from_layout`); padding
            rows (``present`` False) are skipped.
        pose: ``(theta [rad], tx [px], ty [px])`` of eq. 7.

    Raises:
        ValueError: naming the argument, for arrays that are not writable floating numpy
            arrays of those shapes, mismatched sizes, a non-``BlockBoxes`` ``boxes`` or a pose
            that is not 3 finite numbers.
    """
    image = _writable("image", image, 3)
    depth = _writable("depth", depth, 2)
    if image.shape[2] != 3:
        raise ValueError(f"image: expected 3 colour channels, got shape {image.shape}")
    if depth.shape != image.shape[:2]:
        raise ValueError(f"depth: expected shape {image.shape[:2]}, got {depth.shape}")
    if not isinstance(boxes, BlockBoxes):
        raise ValueError(f"boxes: expected a BlockBoxes, got {type(boxes).__name__}")
    theta, tx, ty = host_values(check_array("pose", pose, (3,))).astype(np.float64)
    top_mm = np.asarray(boxes.top_mm, np.float64)
    present = np.asarray(boxes.present, bool)
    scales = FOCAL_PX / (CAMERA_HEIGHT_MM - top_mm)
    areas = np.where(present, 4 * np.prod(np.asarray(boxes.half_size_mm, np.float64), 1), 0.0)
    areas = areas * scales**2
    uv = np.asarray(boxes.centre_mm, np.float64) * [1.0, -1.0] * scales[:, None]
    centre = (areas[:, None] * uv).sum(0) / areas.sum()
    rot = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    for b in np.argsort(top_mm, kind="stable"):
        if not present[b]:
            continue
        scale = scales[b]
        hx, hy = np.asarray(boxes.half_size_mm[b], np.float64)
        angle = float(boxes.angle[b])
        ca, sa = np.cos(angle), np.sin(angle)
        corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        xy = corners @ np.array([[ca, sa], [-sa, ca]]) + np.asarray(boxes.centre_mm[b])
        pix = (xy * [1.0, -1.0] * scale - centre) @ rot.T + [tx, ty]
        rows, cols = polygon(pix[:, 1], pix[:, 0], image.shape[:2])
        image[rows, cols] = boxes.colour[b]
        depth[rows, cols] = top_mm[b]
