"""Facts about paper 003's capture rig, in one place (``shared/data/assembly_rig.md``).

The authors' public resources publish the overhead camera and the block colours; the estimators
(registration, pre-processing) and the test world (``jaxpose.synth``) both read them from here,
so the two can only disagree where a test world deliberately perturbs them.

- **Camera**: a Primesense Carmine RGB-D sensor, 320x240 at 30 Hz (paper 5.1.1), mounted
  :data:`CAMERA_HEIGHT_MM` above the table and rotated 180 degrees about x (looking straight
  down). Intrinsics :data:`RIG_INTRINSICS` as published: ``fx = 268.9122``, ``fy = 269.5376``,
  ``cx = cy = 158.4105`` px (``cy`` equals ``cx`` in the published file and is used as
  published), radial distortion ``k1 = 0.0428, k2 = -0.1565``, no tangential distortion.
- **Block colours** (:data:`COLOURS`): the maximally saturated red, green, blue and yellow of
  sec. 5.3.1, RGB in [0, 1]; yellow is ``(1, 0.75, 0)`` as in the published resources.

Public API: ``Intrinsics``, ``RIG_INTRINSICS``, ``FOCAL_PX``, ``CAMERA_HEIGHT_MM``, ``FPS``,
``COLOURS``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

__all__ = ["Intrinsics", "RIG_INTRINSICS", "FOCAL_PX", "CAMERA_HEIGHT_MM", "FPS", "COLOURS"]


class Intrinsics(NamedTuple):
    """Pinhole intrinsics (pixels, pixel centres at integer coordinates), radial distortion
    ``k1, k2`` and image size."""

    fx: float
    fy: float
    cx: float
    cy: float
    k1: float
    k2: float
    width: int
    height: int

    @property
    def K(self) -> np.ndarray:
        """``(3, 3)`` float64 calibration matrix."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def to_json(self) -> dict[str, float | int]:
        return dict(self._asdict())

    @classmethod
    def from_json(cls, data: Any, where: str = "intrinsics") -> Intrinsics:
        """Read :meth:`to_json` output; ``ValueError`` naming ``where`` and the field."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{where}: expected a JSON object")
        values = []
        for name in cls._fields:
            if name not in data:
                raise ValueError(f"{where}: missing field {name!r}")
            v = data[name]
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
                raise ValueError(f"{where}: {name}: expected a finite number, got {v!r}")
            if name in ("width", "height") and (int(v) != v or v < 1):
                raise ValueError(f"{where}: {name}: expected a positive integer, got {v!r}")
            if name in ("fx", "fy") and v <= 0:
                raise ValueError(f"{where}: {name}: expected a positive focal length, got {v!r}")
            values.append(int(v) if name in ("width", "height") else float(v))
        return cls(*values)


#: The published intrinsics of paper 003's Primesense Carmine; ``cy`` is as published (= ``cx``).
RIG_INTRINSICS = Intrinsics(268.9122, 269.5376, 158.4105, 158.4105, 0.0428, -0.1565, 320, 240)
FOCAL_PX = RIG_INTRINSICS.fx  #: overhead camera focal length fx, px
CAMERA_HEIGHT_MM = 606.0  #: overhead camera centre above the table plane, mm
FPS = 30  #: frame rate of the rig (paper 003 sec. 5.1.1)

#: The maximally saturated block colours of paper 003 sec. 5.3.1 (RGB in [0, 1]).
COLOURS: dict[str, tuple[float, float, float]] = {
    "red": (1.0, 0.0, 0.0),
    "green": (0.0, 1.0, 0.0),
    "blue": (0.0, 0.0, 1.0),
    "yellow": (1.0, 0.75, 0.0),
}
