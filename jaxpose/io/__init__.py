"""On-disk formats: read and validated here, used by methods, eval, synth and the CLI.

An estimator reads its input through this layer, never through the test world that wrote it
(DESIGN.md, "Layers"); the test world writes through it too, so both sides share one format.

Submodules:

    block_video   a block-assembly RGB-D video folder of paper 003 (``rgb/``, ``depth/``,
                  ``intrinsics.json``, ``blocks.json``, optional keyframes, ground truth and
                  labels): ``read_block_video`` (checks the whole folder on opening, decodes
                  frames lazily), ``write_block_video`` (atomic), ``BlockVideoFolder``.
    people_scene  a people scene folder (calibrated views, masks, ground-truth joints):
                  ``read_scene``, ``write_scene`` (atomic), ``Scene``.
"""

from jaxpose.io.block_video import BlockVideoFolder, read_block_video, write_block_video
from jaxpose.io.people_scene import SCENE_FORMAT, Scene, read_scene, write_scene

__all__ = [
    "BlockVideoFolder",
    "read_block_video",
    "write_block_video",
    "SCENE_FORMAT",
    "Scene",
    "read_scene",
    "write_scene",
]
